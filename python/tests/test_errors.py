"""Bad input is a Python exception naming the argument or key, never a crash."""

from __future__ import annotations

import threading

import numpy as np
import pytest

import swarm_bench
from swarm_bench import SwarmBenchError, VecEnv


def env(small: str, **kwargs: object) -> VecEnv:
    e = VecEnv(small, num_envs=2, seed=0, **kwargs)  # type: ignore[arg-type]
    e.reset()
    return e


def good(e: VecEnv) -> np.ndarray:
    return np.zeros((e.num_envs, e.max_agents, 2), dtype=np.float32)


def test_wrong_action_shape(small: str) -> None:
    e = env(small)
    with pytest.raises(ValueError, match=r"actions: expected .*shape \(2, 4, 2\).*got shape \(2, 4\)"):
        e.step(np.zeros((2, 4), dtype=np.float32))


def test_wrong_action_dtype(small: str) -> None:
    e = env(small)
    with pytest.raises(TypeError, match="actions: .*float32.*float64"):
        e.step(np.zeros((2, 4, 2)))


def test_actions_not_an_array(small: str) -> None:
    e = env(small)
    with pytest.raises(TypeError, match="actions: .*got list"):
        e.step([[0.0, 0.0]] * 8)  # type: ignore[arg-type]


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_actions(small: str, bad: float) -> None:
    e = env(small)
    a = good(e)
    a[1, 2, 0] = bad
    with pytest.raises(ValueError, match=r"actions\[1, 2\]"):
        e.step(a)
    e.step(good(e))  # nothing stepped: the env goes on


def test_out_of_range_actions_saturate(small: str) -> None:
    a, b = env(small), env(small)
    big = good(a) + 1.0
    oa, *_ = a.step(big * 50)
    ob, *_ = b.step(big)
    np.testing.assert_array_equal(oa["proprio"], ob["proprio"])


def test_wrong_reset_mask(small: str) -> None:
    e = env(small)
    with pytest.raises(ValueError, match=r"reset_mask: .*shape \(2,\)"):
        e.reset(reset_mask=np.array([True, False, True]))
    with pytest.raises(TypeError, match="reset_mask: .*bool"):
        e.reset(reset_mask=np.array([1, 0]))


def test_unknown_scenario_key() -> None:
    with pytest.raises(ValueError, match="(?s)scenario: .*colour"):
        VecEnv('task = "assemble"\ncolour = 3\n[agents]\ncount = 2\n')


def test_unknown_training_config_key(tmp_path) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(ValueError, match="(?s)scenario: .*learning_rate"):
        VecEnv('learning_rate = 3\n[env]\nkind = "swarm"\n')


def test_absurd_sizes(small: str) -> None:
    with pytest.raises(ValueError, match="agents.count"):
        VecEnv('task = "assemble"\n[agents]\ncount = 100000\n')
    with pytest.raises(ValueError, match="num_envs: .*exceed the limit"):
        VecEnv('task = "assemble"\n[agents]\ncount = 512\n', num_envs=5000)
    with pytest.raises(ValueError, match="num_envs"):
        VecEnv(small, num_envs=0)
    with pytest.raises(ValueError, match="num_threads"):
        VecEnv(small, num_threads=0)


def test_unknown_names(small: str) -> None:
    with pytest.raises(ValueError, match="scenario: .*not a task name"):
        VecEnv("assembly")
    with pytest.raises(ValueError, match="layout"):
        VecEnv(small, layout="grid")
    with pytest.raises(ValueError, match="autoreset_mode"):
        VecEnv(small, autoreset_mode="sometimes")
    with pytest.raises(ValueError, match="render_mode"):
        VecEnv(small, render_mode="human")
    with pytest.raises(ValueError, match="(?s)sensing: .*colour"):
        VecEnv(small, sensing={"colour": 1.0})
    with pytest.raises(ValueError, match="(?s)sensing: .*range"):
        VecEnv(small, sensing={"range": -1.0})
    with pytest.raises(ValueError, match="(?s)sensing: .*range"):
        VecEnv(small, sensing={"range": float("nan")})


def test_step_after_close(small: str) -> None:
    e = env(small)
    e.close()
    assert e.closed
    with pytest.raises(SwarmBenchError, match="closed"):
        e.step(good(e))
    with pytest.raises(SwarmBenchError, match="closed"):
        e.reset()
    e.close()  # closing twice is fine


def test_two_threads_stepping_one_env() -> None:
    # large enough that a step takes long, so the threads overlap
    e = VecEnv("assemble", num_envs=64, seed=0)
    e.reset()
    actions = good(e)
    errors: list[BaseException] = []
    barrier = threading.Barrier(2)

    def run() -> None:
        barrier.wait()
        for _ in range(30):
            try:
                e.step(actions)
            except SwarmBenchError as err:
                errors.append(err)

    threads = [threading.Thread(target=run) for _ in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert errors, "two threads stepped one env at once without an error"
    assert all("another thread" in str(x) for x in errors)


def test_policy_errors(tmp_path, small: str) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(ValueError, match="path: "):
        swarm_bench.Policy.from_run(tmp_path / "missing")
    runs = sorted((swarm_bench_repo() / "results").rglob("policy.safetensors"))
    policy = swarm_bench.Policy.from_run(runs[0].parent)
    with pytest.raises(ValueError, match="observation"):
        policy.act({"agents": np.zeros((1, 2, 2, 2), dtype=np.float32)})


def test_damaged_policy_file(tmp_path) -> None:  # type: ignore[no-untyped-def]
    import shutil

    runs = sorted((swarm_bench_repo() / "results").rglob("policy.safetensors"))
    run = tmp_path / "run"
    shutil.copytree(runs[0].parent, run)
    data = (run / "policy.safetensors").read_bytes()
    (run / "policy.safetensors").write_bytes(data[: len(data) // 2])
    with pytest.raises(ValueError, match="path: "):
        swarm_bench.Policy.from_run(run)


def swarm_bench_repo():  # type: ignore[no-untyped-def]
    from conftest import REPO

    return REPO
