//! Building and running an exported integer network ([`dme::quant::QuantizedNetwork::to_c`]):
//! with the host's C compiler, and for a Kilobot's ATmega328P with `avr-gcc`, run in `simavr`
//! at 8 MHz, with its flash, static RAM, deepest stack and cycles per call measured.
//!
//! The tools are looked up on `PATH`. A test that needs one that is missing fails when `CI` is
//! `true` (CI installs them) and otherwise says that it was skipped ([`require`]).

use dme::quant::{CSource, IntInput, QuantizedNetwork};
use std::fmt::Write as _;
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

/// The path of `program` on `PATH`.
pub fn find(program: &str) -> Option<PathBuf> {
    let path = std::env::var_os("PATH")?;
    std::env::split_paths(&path).map(|d| d.join(program)).find(|p| p.is_file())
}

/// Whether all `programs` are there. When one is missing: a panic under `CI=true`, else a note
/// on stderr that `what` was skipped, and `false`.
pub fn require(programs: &[&str], what: &str) -> bool {
    let missing: Vec<&str> = programs.iter().copied().filter(|p| find(p).is_none()).collect();
    if missing.is_empty() {
        return true;
    }
    let how = "apt-get install gcc-avr avr-libc simavr (.ci/run does)";
    if std::env::var("CI").is_ok_and(|v| v == "true") {
        panic!("{what} needs {} ({how}), and CI must run it", missing.join(", "));
    }
    eprintln!("skipped: {what} needs {} ({how})", missing.join(", "));
    false
}

/// One sample's int8 inputs: each set's rows (flattened) and the flat input.
#[derive(Clone, Debug, PartialEq)]
pub struct Sample {
    /// Per set input, its rows one after the other.
    pub sets: Vec<Vec<i8>>,
    /// Per set input, the number of rows.
    pub counts: Vec<usize>,
    /// The flat input.
    pub flat: Vec<i8>,
}

/// The samples of a batch of int8 inputs.
pub fn samples(input: &IntInput) -> Vec<Sample> {
    let batch = input
        .sets
        .first()
        .map(|s| s.offsets.len() - 1)
        .or(input.flat.as_ref().map(|f| f.nrows()))
        .unwrap_or(0);
    (0..batch)
        .map(|b| Sample {
            sets: input
                .sets
                .iter()
                .map(|s| {
                    s.rows
                        .slice(ndarray::s![s.offsets[b]..s.offsets[b + 1], ..])
                        .iter()
                        .copied()
                        .collect()
                })
                .collect(),
            counts: input.sets.iter().map(|s| s.offsets[b + 1] - s.offsets[b]).collect(),
            flat: input.flat.as_ref().map_or(vec![], |f| f.row(b).to_vec()),
        })
        .collect()
}

/// The samples as bytes, as the test programs read them: per set a row count and the rows,
/// then the flat input.
fn encode(samples: &[Sample]) -> Vec<u8> {
    let mut out = Vec::new();
    for s in samples {
        for (rows, &n) in s.sets.iter().zip(&s.counts) {
            out.push(u8::try_from(n).expect("at most 255 rows"));
            out.extend(rows.iter().map(|&v| v as u8));
        }
        out.extend(s.flat.iter().map(|&v| v as u8));
    }
    out
}

/// Runs a command to its end; returns its stdout and stderr (simavr prints the UART there).
fn run(cmd: &mut Command, what: &str) -> String {
    let out = cmd.output().unwrap_or_else(|e| panic!("{what}: cannot start: {e}"));
    let text =
        String::from_utf8_lossy(&out.stdout).into_owned() + &String::from_utf8_lossy(&out.stderr);
    assert!(
        out.status.success(),
        "{what} failed ({}):\n{text}\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    text
}

fn write_sources(c: &CSource, prefix: &str, dir: &Path) {
    std::fs::create_dir_all(dir).unwrap();
    std::fs::write(dir.join(format!("{prefix}.h")), &c.header).unwrap();
    std::fs::write(dir.join(format!("{prefix}.c")), &c.source).unwrap();
}

/// The call of `PREFIX_act` on the buffers `in_k` and `flat_in`, into `out`.
fn call(q: &QuantizedNetwork, prefix: &str) -> String {
    let mut args: Vec<String> = (0..q.sets().len()).map(|k| format!("in_{k}, n_{k}")).collect();
    if q.flat().is_some() {
        args.push("flat_in".into());
    }
    args.push("out".into());
    format!("{prefix}_act({})", args.join(", "))
}

/// Builds the exported network with the host's `cc -std=c99 -Wall -Werror` and returns its
/// outputs on `samples`.
pub fn host_outputs(
    q: &QuantizedNetwork,
    c: &CSource,
    prefix: &str,
    samples: &[Sample],
    dir: &Path,
) -> Vec<Vec<i8>> {
    write_sources(c, prefix, dir);
    let mut main = format!("#include <stdio.h>\n#include \"{prefix}.h\"\n\nint main(void) {{\n");
    for (k, s) in q.sets().iter().enumerate() {
        writeln!(main, "    static int8_t in_{k}[255 * {}];\n    uint8_t n_{k};", s.din).unwrap();
    }
    if let Some(f) = q.flat() {
        writeln!(main, "    static int8_t flat_in[{}];", f.din.max(1)).unwrap();
    }
    writeln!(main, "    int8_t out[{}];\n    int c;\n    for (;;) {{", q.output_dim()).unwrap();
    for (k, s) in q.sets().iter().enumerate() {
        writeln!(
            main,
            "        if ((c = getchar()) == EOF) return 0;\n        n_{k} = (uint8_t)c;"
        )
        .unwrap();
        writeln!(
            main,
            "        if (fread(in_{k}, 1, (size_t)n_{k} * {}, stdin) != (size_t)n_{k} * \
            {}) return 1;",
            s.din, s.din
        )
        .unwrap();
    }
    if let Some(f) = q.flat() {
        if q.sets().is_empty() {
            writeln!(
                main,
                "        if ((c = getchar()) == EOF) return 0;\n        ungetc(c, stdin);"
            )
            .unwrap();
        }
        writeln!(main, "        if (fread(flat_in, 1, {0}, stdin) != {0}) return 1;", f.din)
            .unwrap();
    }
    writeln!(
        main,
        "        {};\n        fwrite(out, 1, {}, stdout);\n    }}\n}}",
        call(q, prefix),
        q.output_dim()
    )
    .unwrap();
    std::fs::write(dir.join("main.c"), main).unwrap();
    let exe = dir.join("host-act");
    run(
        Command::new("cc")
            .args(["-std=c99", "-Wall", "-Werror", "-O2", "-o"])
            .arg(&exe)
            .arg(dir.join("main.c"))
            .arg(dir.join(format!("{prefix}.c"))),
        "cc",
    );
    let mut child = Command::new(&exe)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .spawn()
        .expect("the host program starts");
    let input = encode(samples);
    let mut stdin = child.stdin.take().expect("piped");
    let writer = std::thread::spawn(move || stdin.write_all(&input));
    let out = child.wait_with_output().expect("the host program ends");
    writer.join().expect("the writer ends").expect("the samples are written");
    assert!(out.status.success(), "the host program failed: {}", out.status);
    out.stdout.chunks(q.output_dim()).map(|c| c.iter().map(|&b| b as i8).collect()).collect()
}

/// Sizes of an AVR program, from `avr-size`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct AvrSize {
    /// Flash: code and constant tables (`.text` + `.data`'s initial values).
    pub flash: usize,
    /// Static RAM: `.data` + `.bss`.
    pub static_ram: usize,
}

fn avr_size(elf: &Path) -> AvrSize {
    let text = run(Command::new("avr-size").arg(elf), "avr-size");
    let nums: Vec<usize> = text
        .lines()
        .nth(1)
        .expect("avr-size prints a line per file")
        .split_whitespace()
        .take(3)
        .map(|v| v.parse().expect("a size"))
        .collect();
    AvrSize { flash: nums[0] + nums[1], static_ram: nums[1] + nums[2] }
}

fn avr_gcc(dir: &Path, prefix: &str, main: &str, elf: &Path) {
    std::fs::write(dir.join("avr-main.c"), main).unwrap();
    run(
        Command::new("avr-gcc")
            .args([
                "-mmcu=atmega328p",
                "-DF_CPU=8000000UL",
                "-Os",
                "-std=c99",
                "-Wall",
                "-Werror",
                "-o",
            ])
            .arg(elf)
            .arg(dir.join("avr-main.c"))
            .arg(dir.join(format!("{prefix}.c"))),
        "avr-gcc",
    );
}

/// The exported network built with `avr-gcc -mmcu=atmega328p -Os` beside a minimal `main` that
/// calls it once: what it costs a robot's program.
pub fn avr_minimal(q: &QuantizedNetwork, c: &CSource, prefix: &str, dir: &Path) -> AvrSize {
    write_sources(c, prefix, dir);
    let mut main = format!(
        "#include \"{prefix}.h\"\n\nvolatile int8_t sink;\n\nint main(void) {{\n    uint8_t i;\n"
    );
    for (k, s) in q.sets().iter().enumerate() {
        writeln!(
            main,
            "    static volatile int8_t v_{k}[{}];\n    int8_t in_{k}[{}];\n    uint8_t n_{k} = 1;",
            s.din, s.din
        )
        .unwrap();
        writeln!(main, "    for (i = 0; i < {}; i++) in_{k}[i] = v_{k}[i];", s.din).unwrap();
    }
    if let Some(f) = q.flat() {
        writeln!(main, "    int8_t flat_in[{}] = {{0}};", f.din.max(1)).unwrap();
    }
    writeln!(
        main,
        "    int8_t out[{}];\n    {};\n    sink = out[0];\n    return 0;\n}}",
        q.output_dim(),
        call(q, prefix)
    )
    .unwrap();
    let elf = dir.join("minimal.elf");
    avr_gcc(dir, prefix, &main, &elf);
    avr_size(&elf)
}

/// What the exported network did in simavr.
#[derive(Clone, Debug, PartialEq)]
pub struct AvrRun {
    /// Its outputs, per sample.
    pub outputs: Vec<Vec<i8>>,
    /// CPU cycles of each call (timer 1 at the clock rate).
    pub cycles: Vec<u32>,
    /// The deepest stack of the test program (`main`, the call and the serial printing), by
    /// stack painting: RAM above the static data filled with a pattern before `main`, the
    /// untouched bytes counted at the end.
    pub stack: usize,
    /// The test program's sizes.
    pub size: AvrSize,
}

/// Runs the exported network on `samples` in simavr (ATmega328P at 8 MHz), the samples stored
/// in flash beside it.
pub fn avr_run(
    q: &QuantizedNetwork,
    c: &CSource,
    prefix: &str,
    samples: &[Sample],
    dir: &Path,
) -> AvrRun {
    write_sources(c, prefix, dir);
    let data = encode(samples);
    let most: Vec<usize> = (0..q.sets().len())
        .map(|k| samples.iter().map(|s| s.counts[k]).max().unwrap_or(0).max(1))
        .collect();
    let mut m = String::from(AVR_PRELUDE);
    writeln!(
        m,
        "#include \"{prefix}.h\"\n\nstatic const uint8_t samples[{}] PROGMEM = {{",
        data.len().max(1)
    )
    .unwrap();
    for chunk in data.chunks(24) {
        writeln!(m, "    {},", chunk.iter().map(|b| b.to_string()).collect::<Vec<_>>().join(", "))
            .unwrap();
    }
    if data.is_empty() {
        m.push_str("    0,\n");
    }
    m.push_str("};\n\nint main(void) {\n    uint16_t at = 0, s;\n    uint8_t i;\n");
    for (k, s) in q.sets().iter().enumerate() {
        writeln!(m, "    static int8_t in_{k}[{}];\n    uint8_t n_{k};", most[k] * s.din).unwrap();
    }
    if let Some(f) = q.flat() {
        writeln!(m, "    static int8_t flat_in[{}];", f.din.max(1)).unwrap();
    }
    writeln!(
        m,
        "    int8_t out[{}];\n    uart_init();\n    for (s = 0; s < {}; s++) {{",
        q.output_dim(),
        samples.len()
    )
    .unwrap();
    for (k, st) in q.sets().iter().enumerate() {
        writeln!(m, "        n_{k} = pgm_read_byte(samples + at++);").unwrap();
        writeln!(
            m,
            "        {{ uint16_t j; for (j = 0; j < (uint16_t)n_{k} * {}; j++) in_{k}[j] = \
                (int8_t)pgm_read_byte(samples + at++); }}",
            st.din
        )
        .unwrap();
    }
    if let Some(f) = q.flat() {
        writeln!(
            m,
            "        for (i = 0; i < {}; i++) flat_in[i] = (int8_t)pgm_read_byte(samples + at++);",
            f.din
        )
        .unwrap();
    }
    writeln!(
        m,
        "        timer_start();\n        {};\n        uint32_t cycles = timer_stop();",
        call(q, prefix)
    )
    .unwrap();
    writeln!(
        m,
        "        put('o');\n        for (i = 0; i < {}; i++) {{ put(' '); puti(out[i]); }}",
        q.output_dim()
    )
    .unwrap();
    m.push_str(
        "        put(' '); putu(cycles); put('\\n');\n    }\n    put('s'); put(' '); \
        putu(stack_used()); put('\\n');\n    cli();\n    sleep_cpu();\n    return 0;\n}\n",
    );
    let elf = dir.join("run.elf");
    avr_gcc(dir, prefix, &m, &elf);
    let size = avr_size(&elf);
    let text = run(
        Command::new("timeout")
            .args(["600", "simavr", "-m", "atmega328p", "-f", "8000000"])
            .arg(&elf),
        "simavr",
    );
    let mut outputs = Vec::new();
    let mut cycles = Vec::new();
    let mut stack = None;
    for line in text.lines() {
        let line = strip_ansi(line);
        let line = line.trim_end_matches('.');
        let mut words = line.split_whitespace();
        match words.next() {
            Some("o") => {
                let v: Vec<i64> = words.map(|w| w.parse().expect("a number")).collect();
                let (c, o) = v.split_last().expect("outputs and cycles");
                outputs.push(o.iter().map(|&x| x as i8).collect());
                cycles.push(*c as u32);
            }
            Some("s") => stack = words.next().map(|w| w.parse().expect("a byte count")),
            _ => {}
        }
    }
    assert_eq!(
        outputs.len(),
        samples.len(),
        "simavr printed {} results for {} samples:\n{text}",
        outputs.len(),
        samples.len()
    );
    AvrRun { outputs, cycles, stack: stack.expect("the stack line"), size }
}

fn strip_ansi(s: &str) -> String {
    let mut out = String::new();
    let mut chars = s.chars();
    while let Some(c) = chars.next() {
        if c == '\u{1b}' {
            for d in chars.by_ref() {
                if d.is_ascii_alphabetic() {
                    break;
                }
            }
        } else {
            out.push(c);
        }
    }
    out
}

/// The test program's serial output (simavr prints what the UART sends), cycle counting with
/// timer 1, and stack painting.
const AVR_PRELUDE: &str = include_str!("c_harness/avr_prelude.c");
