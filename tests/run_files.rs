//! A run folder's files after damage and crashes: the log is read back checked (a damaged log is
//! an error naming its line, never repaired silently), a row cut mid-append is dropped, and every
//! file is replaced atomically.

use swarm_bench::train::{RunDir, RunLog, RunOptions, TrainConfig, Trainer};

use dme_suite::fixtures::TinyRun;
use std::sync::LazyLock;

static TINY: LazyLock<String> = LazyLock::new(|| TinyRun::default().toml());

fn tiny_run(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("swarm-run-files-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let config = TrainConfig::from_toml(&TINY, &[]).unwrap();
    Trainer::new(config).unwrap().run_in(&RunDir::new(&dir), RunOptions::default()).unwrap();
    dir
}

fn resume_to_4(dir: &std::path::Path) -> Result<(), String> {
    let t =
        Trainer::resume(&RunDir::new(dir), &["iterations=4".into()]).map_err(|e| e.to_string())?;
    t.run_in(&RunDir::new(dir), RunOptions::default()).map(|_| ()).map_err(|e| e.to_string())
}

fn edit_log(dir: &std::path::Path, f: impl FnOnce(String) -> String) {
    let p = dir.join("log.csv");
    std::fs::write(&p, f(std::fs::read_to_string(&p).unwrap())).unwrap();
}

#[test]
fn an_emptied_log_is_an_error_on_resume_not_a_fresh_history() {
    let dir = tiny_run("empty");
    edit_log(&dir, |_| String::new());
    let e = resume_to_4(&dir).unwrap_err();
    assert!(e.contains("log.csv") && e.contains("not a training log"), "{e}");
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn a_duplicated_or_unnumbered_row_is_an_error_naming_its_line() {
    let dir = tiny_run("duplicate");
    let original = std::fs::read_to_string(dir.join("log.csv")).unwrap();
    let lines: Vec<&str> = original.lines().collect();
    edit_log(&dir, |_| format!("{}\n{}\n{}\n{}\n", lines[0], lines[1], lines[1], lines[2]));
    let e = resume_to_4(&dir).unwrap_err();
    assert!(
        e.contains("line 3") && e.contains("iteration 1 where 2 was due") && e.contains("damaged"),
        "{e}"
    );

    edit_log(&dir, |_| format!("{}\n{}\nx{}\n", lines[0], lines[1], lines[2]));
    let e = RunLog::read(&dir.join("log.csv")).unwrap_err().to_string();
    assert!(e.contains("line 3") && e.contains("not a number"), "{e}");

    edit_log(&dir, |_| format!("{}\n{}\n", lines[0], lines[1]));
    let e = resume_to_4(&dir).unwrap_err();
    assert!(e.contains("ends at iteration 1 but the checkpoint is at 2"), "{e}");

    let bad_value = lines[1].replacen("1,8,", "1,eight,", 1);
    edit_log(&dir, |_| format!("{}\n{bad_value}\n{}\n", lines[0], lines[2]));
    let e = RunLog::read(&dir.join("log.csv")).unwrap_err().to_string();
    assert!(e.contains("line 2: column env_steps is \"eight\", not a number"), "{e}");
    // a count that is a number but not a whole one reads, and fails where a count is asked for
    edit_log(&dir, |_| {
        format!("{}\n{}\n{}\n", lines[0], lines[1].replacen("1,8,", "1,8.5,", 1), lines[2])
    });
    let e = RunLog::read(&dir.join("log.csv"))
        .unwrap()
        .parsed::<u64>("env_steps")
        .unwrap_err()
        .to_string();
    assert!(e.contains("line 2") && e.contains("env_steps"), "{e}");
    // an episode statistic that is not finite is damage, not history to carry over on resume
    // (a campaign seed found an `inf` return resumed and logged again)
    let fields: Vec<&str> = lines[1].split(',').collect();
    let inf_return = [&fields[..2], &["inf"], &fields[3..]].concat().join(",");
    edit_log(&dir, |_| format!("{}\n{inf_return}\n{}\n", lines[0], lines[2]));
    let e = resume_to_4(&dir).unwrap_err();
    assert!(e.contains("line 2: column return_mean is \"inf\", not a finite number"), "{e}");
    // nor under a renamed column (the second campaign seed's find): the resumed run would write
    // it under its own header
    let renamed = lines[0].replacen("return_mean", "rEturn_mean", 1);
    edit_log(&dir, |_| format!("{renamed}\n{inf_return}\n{}\n", lines[2]));
    let e = resume_to_4(&dir).unwrap_err();
    assert!(
        e.contains("line 1: column 3 is \"rEturn_mean\" where this run writes \"return_mean\""),
        "{e}"
    );
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn a_row_cut_mid_append_after_the_checkpoint_is_dropped_on_resume() {
    let dir = tiny_run("torn");
    let whole = std::fs::read_to_string(dir.join("log.csv")).unwrap();
    let third = whole.lines().nth(2).unwrap().replacen("2,16,", "3,24,", 1);
    // a crash mid-append leaves part of a row and no newline
    edit_log(&dir, |s| format!("{s}{}", &third[..third.len() / 2]));
    assert_eq!(
        RunLog::read(&dir.join("log.csv")).unwrap().rows().len(),
        2,
        "the torn row is left out"
    );
    resume_to_4(&dir).unwrap();
    let log = RunLog::read(&dir.join("log.csv")).unwrap();
    let iterations: Vec<usize> = log.column("iteration").unwrap().iter().map(|&(i, _)| i).collect();
    assert_eq!(iterations, [1, 2, 3, 4]);
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn every_file_a_crash_can_leave_marks_a_folder_as_holding_a_run() {
    let dir = tiny_run("marks");
    assert_eq!(RunDir::new(&dir).run_file(), Some("config.toml"));
    let empty = dir.join("empty");
    std::fs::create_dir(&empty).unwrap();
    assert_eq!(RunDir::new(&empty).run_file(), None);
    // between the checkpoint swap's two renames only checkpoint.old and checkpoint.tmp exist
    std::fs::create_dir(empty.join("checkpoint.old")).unwrap();
    assert_eq!(RunDir::new(&empty).run_file(), Some("checkpoint.old"));
    // no temporary files are left beside the run's files
    let names: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert!(names.iter().all(|n| !n.starts_with('.') && !n.ends_with(".tmp")), "{names:?}");
    std::fs::remove_dir_all(dir).unwrap();
}

#[cfg(unix)]
#[test]
fn atomic_writes_keep_devices_and_pipes_and_follow_links() {
    use std::os::unix::fs::FileTypeExt;
    let dir = std::env::temp_dir().join(format!("swarm-run-files-{}-special", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    // a pipe (as /dev/null or /dev/stdout would be) is written in place, not replaced by a file
    let fifo = dir.join("pipe");
    let c = std::ffi::CString::new(fifo.to_str().unwrap()).unwrap();
    // SAFETY: mkfifo reads the NUL-terminated path it is given
    assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0);
    let reader = {
        let fifo = fifo.clone();
        std::thread::spawn(move || std::fs::read(fifo).unwrap())
    };
    swarm_bench::store::write_atomic(&fifo, b"through the pipe").unwrap();
    assert_eq!(reader.join().unwrap(), b"through the pipe");
    assert!(
        std::fs::symlink_metadata(&fifo).unwrap().file_type().is_fifo(),
        "the pipe was replaced"
    );
    // a link is followed: the file it points to is replaced, the link stays
    let real = dir.join("real.json");
    std::fs::write(&real, b"old").unwrap();
    let link = dir.join("link.json");
    std::os::unix::fs::symlink(&real, &link).unwrap();
    swarm_bench::store::write_atomic(&link, b"new").unwrap();
    assert!(std::fs::symlink_metadata(&link).unwrap().file_type().is_symlink());
    assert_eq!(std::fs::read(&real).unwrap(), b"new");
    std::fs::remove_dir_all(dir).unwrap();
}

/// Temporary files of killed atomic writes (`.NAME.XXXXXX`) are removed when the folder is next
/// opened for writing (its lock taken); anything else is left alone.
#[test]
fn temporaries_of_killed_writes_are_removed_when_the_folder_is_next_locked() {
    let dir = tiny_run("temporaries");
    let names = [
        ".log.csv.a1B2c3",
        ".policy.safetensors.Zz9Yy8",
        ".eval.json.000000",
        ".notes.txt.a1B2c3",
        ".log.csv.toolong7",
        "keep.me",
    ];
    for n in names {
        std::fs::write(dir.join(n), b"partial").unwrap();
    }
    drop(RunDir::new(&dir).lock().unwrap());
    let left: Vec<bool> = names.iter().map(|n| dir.join(n).exists()).collect();
    assert_eq!(left, [false, false, false, true, true, true], "{names:?}");
    assert!(dir.join("log.csv").exists() && dir.join("policy.safetensors").exists());
    std::fs::remove_dir_all(dir).unwrap();
}
