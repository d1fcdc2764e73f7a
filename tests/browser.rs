//! The episode page in a real headless Chromium, driven over WebDriver (Debian's `chromium` and
//! `chromium-driver`): it loads without a console error, screenshots at steps 0 and 100 show
//! the agents where the page's data puts them, play advances the step, the timeline and the
//! arrow keys move it, clicking an agent opens its panel, and a 512-agent page loads.
//! Screenshots go to `target/browser/`. Without a browser the test is skipped with a notice;
//! under `CI=true` a missing browser fails it (`.ci/run` installs one).

use base64::Engine;
use serde_json::{json, Value};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};
use swarm_bench::sim::scenario::Scenario;
use swarm_bench::sim::scripted::ScriptedPolicy;
use swarm_bench::train::{RunDir, SwarmActor};
use swarm_bench::viz::page::{self, Page};
use swarm_bench::viz::render::Actor;

const OUT: &str = "target/browser";

fn find(names: &[&str]) -> Option<PathBuf> {
    let path = std::env::var_os("PATH")?;
    names.iter().find_map(|n| std::env::split_paths(&path).map(|d| d.join(n)).find(|p| p.is_file()))
}

/// chromedriver and a WebDriver session on one headless Chromium.
struct Browser {
    driver: Child,
    base: String,
}

impl Drop for Browser {
    fn drop(&mut self) {
        let _ = ureq::delete(&self.base).call();
        let _ = self.driver.kill();
        let _ = self.driver.wait();
    }
}

impl Browser {
    fn start(chrome: &Path, driver: &Path) -> Browser {
        let port = std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
        let child = Command::new(driver)
            .arg(format!("--port={port}"))
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("chromedriver starts");
        let root = format!("http://127.0.0.1:{port}");
        let t0 = Instant::now();
        while ureq::get(&format!("{root}/status")).call().is_err() {
            assert!(t0.elapsed() < Duration::from_secs(20), "chromedriver did not answer");
            std::thread::sleep(Duration::from_millis(100));
        }
        let caps = json!({"capabilities": {"alwaysMatch": {
            "browserName": "chrome",
            "goog:loggingPrefs": {"browser": "ALL"},
            "goog:chromeOptions": {
                "binary": chrome,
                "args": ["--headless=new", "--no-sandbox", "--disable-gpu",
                    "--disable-dev-shm-usage", "--window-size=1400,1100",
                    "--force-device-scale-factor=1", "--allow-file-access-from-files"],
            },
        }}});
        let mut b = Browser { driver: child, base: root.clone() };
        let r = post(&format!("{root}/session"), caps);
        b.base = format!("{root}/session/{}", r["sessionId"].as_str().expect("a session"));
        b
    }

    fn post(&self, path: &str, body: Value) -> Value {
        post(&format!("{}/{path}", self.base), body)
    }

    fn script(&self, js: &str) -> Value {
        self.post("execute/sync", json!({"script": js, "args": []}))
    }

    fn open(&self, file: &Path) {
        let url = format!("file://{}", std::fs::canonicalize(file).unwrap().display());
        self.post("url", json!({ "url": url }));
        let t0 = Instant::now();
        while self.script("return document.body.dataset.ready === 'true'") != json!(true) {
            assert!(t0.elapsed() < Duration::from_secs(30), "the page never got ready");
            std::thread::sleep(Duration::from_millis(50));
        }
    }

    /// Console entries of level SEVERE since the last call.
    fn console_errors(&self) -> Vec<String> {
        let log = self.post("se/log", json!({"type": "browser"}));
        log.as_array()
            .map(|a| {
                a.iter()
                    .filter(|e| e["level"] == "SEVERE")
                    .map(|e| e["message"].to_string())
                    .collect()
            })
            .unwrap_or_default()
    }

    fn keys(&self, key: &str) {
        let down_up =
            [json!({"type": "keyDown", "value": key}), json!({"type": "keyUp", "value": key})];
        self.post(
            "actions",
            json!({"actions": [{"type": "key", "id": "keyboard", "actions": down_up}]}),
        );
    }

    /// A mouse click at viewport coordinates.
    fn click(&self, x: f64, y: f64) {
        let moves = [
            json!({"type": "pointerMove", "x": x.round() as i64, "y": y.round() as i64,
                "origin": "viewport"}),
            json!({"type": "pointerDown", "button": 0}),
            json!({"type": "pointerUp", "button": 0}),
        ];
        self.post(
            "actions",
            json!({"actions": [{"type": "pointer", "id": "mouse",
                "parameters": {"pointerType": "mouse"}, "actions": moves}]}),
        );
    }

    /// A screenshot: its bytes, row length and channels (RGB or RGBA), also saved as `name`
    /// under target/browser.
    fn screenshot(&self, name: &str) -> (Vec<u8>, usize, usize) {
        let r = ureq::get(&format!("{}/screenshot", self.base)).call().unwrap();
        let v: Value = r.into_json().unwrap();
        let png_bytes =
            base64::engine::general_purpose::STANDARD.decode(v["value"].as_str().unwrap()).unwrap();
        std::fs::write(Path::new(OUT).join(name), &png_bytes).unwrap();
        let mut dec = png::Decoder::new(std::io::Cursor::new(png_bytes));
        dec.set_transformations(png::Transformations::normalize_to_color8());
        let mut reader = dec.read_info().unwrap();
        let mut buf = vec![0; reader.output_buffer_size().unwrap()];
        let info = reader.next_frame(&mut buf).unwrap();
        let channels = info.color_type.samples();
        buf.truncate(info.buffer_size());
        (buf, info.width as usize * channels, channels)
    }

    fn step(&self) -> i64 {
        self.script("return viewer.t").as_i64().unwrap()
    }
}

fn post(url: &str, body: Value) -> Value {
    match ureq::post(url).send_json(body) {
        Ok(r) => r.into_json::<Value>().unwrap()["value"].clone(),
        Err(ureq::Error::Status(code, r)) => {
            panic!("WebDriver {url}: {code} {}", r.into_string().unwrap_or_default())
        }
        Err(e) => panic!("WebDriver {url}: {e}"),
    }
}

/// Checks that every agent of `frame` shows the Kilobot's body colour on the screenshot, at a
/// point half a radius behind its centre (its heading bar starts at the centre).
fn agents_where_the_data_says(
    b: &Browser,
    shot: &(Vec<u8>, usize, usize),
    page: &Page,
    frame: usize,
) {
    let rect = b.script(
        "const r = document.getElementById('arena-0').getBoundingClientRect(); \
         return [r.left, r.top, r.width];",
    );
    let [left, top, width] = [0, 1, 2].map(|i| rect[i].as_f64().unwrap());
    let (px, stride, channels) = shot;
    let half = page.scene.arena_half as f64;
    let radius = page.scene.agent_radius as f64;
    let ep = &page.runs[0].1;
    for (a, p) in ep.frames[frame][..ep.agents].iter().enumerate() {
        let (x, y) = (
            p.x as f64 - 0.5 * radius * (p.theta as f64).cos(),
            p.y as f64 - 0.5 * radius * (p.theta as f64).sin(),
        );
        let col = (left + (x + half) / (2.0 * half) * width).floor() as usize;
        let row = (top + (half - y) / (2.0 * half) * width).floor() as usize;
        let i = row * stride + col * channels;
        let rgb = [px[i] as i32, px[i + 1] as i32, px[i + 2] as i32];
        let body = [150, 160, 175];
        let near = rgb.iter().zip(body).all(|(c, k)| (c - k).abs() <= 12);
        assert!(near, "frame {frame} agent {a}: pixel ({col}, {row}) is {rgb:?}, not {body:?}");
    }
}

#[test]
fn the_page_plays_scrubs_and_inspects_in_chromium() {
    let (chrome, driver) =
        (find(&["chromium", "chromium-browser", "google-chrome"]), find(&["chromedriver"]));
    let (Some(chrome), Some(driver)) = (chrome, driver) else {
        let ci = std::env::var("CI").is_ok_and(|v| v == "true");
        assert!(!ci, "CI=true: the browser test needs chromium and chromedriver on PATH");
        eprintln!(
            "skipped: no chromium and chromedriver on PATH (Debian: apt-get install chromium \
             chromium-driver); .ci/run installs them"
        );
        return;
    };
    std::fs::create_dir_all(OUT).unwrap();
    // the committed trained assembly policy's episode
    let run = RunDir::new("results/assembly/mean-max/seed-102").load().unwrap();
    let scenario = run.config.scenario().unwrap().clone();
    let actor = Actor::Trained(Box::new(SwarmActor::new(&run.config, run.policy).unwrap()));
    let rec = page::record(&scenario, actor, 0, 512, "mean/max").unwrap();
    let html = page::page_html(&scenario, 0, &[rec]).unwrap();
    let file = Path::new(OUT).join("episode.html");
    std::fs::write(&file, &html).unwrap();
    let data = page::read_page(&html).unwrap();

    let b = Browser::start(&chrome, &driver);
    b.open(&file);
    assert_eq!(b.console_errors(), Vec::<String>::new());
    let shot = b.screenshot("step-0.png");
    agents_where_the_data_says(&b, &shot, &data, 0);
    b.script("viewer.go(100)");
    let shot = b.screenshot("step-100.png");
    agents_where_the_data_says(&b, &shot, &data, 100);

    // the arrow keys (the page has the focus), then play with the space bar
    let help = b.script(
        "const r = document.querySelector('.help').getBoundingClientRect(); \
         return [r.left, r.top];",
    );
    b.click(help[0].as_f64().unwrap() + 5.0, help[1].as_f64().unwrap() + 5.0);
    b.keys("\u{E014}"); // ArrowRight
    b.keys("\u{E014}");
    b.keys("\u{E012}"); // ArrowLeft
    assert_eq!(b.step(), 101);
    b.keys(" ");
    std::thread::sleep(Duration::from_millis(600));
    b.keys(" ");
    let after = b.step();
    assert!(after > 101, "play advanced from 101 to {after}");
    assert_eq!(b.script("return viewer.playing"), json!(false));

    // the timeline: a click at its middle scrubs there
    let r = b.script(
        "const r = document.getElementById('timeline').getBoundingClientRect(); \
         return [r.left, r.top, r.width, r.height];",
    );
    let [l, t, w, h] = [0, 1, 2, 3].map(|i| r[i].as_f64().unwrap());
    b.click(l + w / 2.0, t + h / 2.0);
    let mid = b.step();
    assert!((226..=286).contains(&mid), "the timeline's middle is step {mid}");

    // clicking agent 3 opens its panel with its sensed sets and their shares
    let p = &data.runs[0].1.frames[mid as usize][3];
    let rect = b.script(
        "const r = document.getElementById('arena-0').getBoundingClientRect(); \
         return [r.left, r.top, r.width];",
    );
    let [left, top, width] = [0, 1, 2].map(|i| rect[i].as_f64().unwrap());
    let half = data.scene.arena_half as f64;
    b.click(
        left + (p.x as f64 + half) / (2.0 * half) * width,
        top + (half - p.y as f64) / (2.0 * half) * width,
    );
    assert_eq!(b.script("return viewer.selected"), json!(3));
    let panel =
        b.script("const p = document.getElementById('panel'); return [p.hidden, p.innerText];");
    assert_eq!(panel[0], json!(false));
    let text = panel[1].as_str().unwrap();
    assert!(text.contains(&format!("agent 3, step {mid}")), "{text}");
    assert!(text.contains("agents set: 9 sensed") && text.contains("max share"), "{text}");
    b.screenshot("agent-3.png");
    assert_eq!(b.console_errors(), Vec::<String>::new());

    // the documented maximum: 512 agents, no inspection data, a notice
    let s = Scenario::from_toml(
        "task = \"push\"\n[agents]\ncount = 512\n[[objects]]\nshape = \"square\"\nsize = 0.1\n\
         count = 4\n",
    )
    .unwrap();
    let rec = page::record(&s, Actor::Scripted(ScriptedPolicy::Random), 1, 512, "random").unwrap();
    let big = Path::new(OUT).join("512-agents.html");
    std::fs::write(&big, page::page_html(&s, 1, &[rec]).unwrap()).unwrap();
    b.open(&big);
    b.script("viewer.go(512)");
    b.screenshot("512-agents.png");
    assert_eq!(b.console_errors(), Vec::<String>::new());
    let notice = b.script("return document.getElementById('notice').innerText");
    assert!(notice.as_str().unwrap().contains("512 agents"), "{notice}");
}
