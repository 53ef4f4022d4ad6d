//! The `capstan` binary end to end: scenario printing and parsing, the
//! offline experiment's JSON and its determinism, its figures, clear errors.

use std::process::Command;

fn capstan(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_capstan"))
        .args(args)
        .output()
        .expect("capstan runs")
}

/// Pixels of each scheme's colour in the PNG at `path`, after checking it
/// is a figure of the size the plots are drawn at.
fn scheme_pixels(path: &std::path::Path) -> Vec<(control::Scheme, usize)> {
    let file = std::fs::File::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut reader = png::Decoder::new(file).read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).unwrap();
    assert_eq!((info.width, info.height), (1200, 700), "{}", path.display());
    assert_eq!(info.color_type, png::ColorType::Rgb, "{}", path.display());
    let rgb: Vec<&[u8]> = buf[..info.buffer_size()].chunks_exact(3).collect();
    control::Scheme::ALL
        .iter()
        .map(|&s| {
            let c = eval::plots::colour(s);
            let n = rgb.iter().filter(|p| **p == [c.0, c.1, c.2]).count();
            (s, n)
        })
        .collect()
}

/// Asserts every scheme is drawn in `path` with more pixels than its legend
/// entry alone (at most a 16 x 12 swatch) would give.
fn assert_every_scheme_drawn(path: &std::path::Path) {
    for (scheme, n) in scheme_pixels(path) {
        assert!(n > 500, "{}: {scheme} has {n} pixels", path.display());
    }
}

/// A file `name` in a scratch folder of its own, removed with the folder.
fn temp(name: &str) -> (testkit::ScratchDir, std::path::PathBuf) {
    let dir = testkit::scratch_dir(&format!("cli-{name}"));
    let path = dir.join(name);
    (dir, path)
}

/// Whether `a` and `b` agree to `rel` of their size.
fn close(a: f64, b: f64, rel: f64) -> bool {
    (a - b).abs() <= rel * a.abs().max(b.abs())
}

/// A scheme's figures are of one run of the paper's four equal periods:
/// the MSE is their periods' mean (to the sample a period boundary moves),
/// no error is below the root of the mean square, and each recovery lies
/// within the run.
fn scheme_figures_agree(s: &serde_json::Value, duration_s: f64) {
    let name = &s["name"];
    let periods: Vec<f64> = s["period_mse_mm2"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p.as_f64().unwrap())
        .collect();
    assert_eq!(periods.len(), 4, "{name}");
    let (mse, max) = (
        s["mse_mm2"].as_f64().unwrap(),
        s["max_abs_error_mm"].as_f64().unwrap(),
    );
    let mean = periods.iter().sum::<f64>() / 4.0;
    assert!(
        mse > 0.0 && close(mse, mean, 1e-3),
        "{name}: MSE {mse}, periods' mean {mean}"
    );
    assert!(
        max >= mse.sqrt(),
        "{name}: max error {max} mm under the RMS"
    );
    let recovery = s["recovery_s"].as_array().unwrap();
    assert_eq!(recovery.len(), 3, "{name}");
    for r in recovery {
        let r = r.as_f64().unwrap();
        assert!((0.0..=duration_s).contains(&r), "{name}: recovery {r} s");
    }
}

#[test]
fn default_scenario_round_trips_through_the_cli() {
    let out = capstan(&["scenario", "default"]);
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(text.contains("initial_phi_l_deg = 160.0"));
    let (_dir, path) = temp("scenario.toml");
    std::fs::write(
        &path,
        text.replace("duration_s = 40.0", "duration_s = 31.0"),
    )
    .unwrap();
    let out = capstan(&[
        "experiment",
        "--offline",
        "--scenario",
        path.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn bad_scenario_field_is_named() {
    let text = String::from_utf8(capstan(&["scenario", "default"]).stdout).unwrap();
    let (_dir, path) = temp("bad.toml");
    std::fs::write(&path, text.replace("rate_hz = ", "rate_hx = ")).unwrap();
    let out = capstan(&[
        "experiment",
        "--offline",
        "--scenario",
        path.to_str().unwrap(),
    ]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("rate_hx"), "{err}");
}

#[test]
fn experiment_json_has_every_scheme_and_is_bit_identical_across_runs() {
    let ((_dir_a, a), (_dir_b, b)) = (temp("a.json"), temp("b.json"));
    let plots = a.with_file_name("plots");
    for (p, plot_args) in [(&a, vec!["--plots", plots.to_str().unwrap()]), (&b, vec![])] {
        let mut args = vec!["experiment", "--offline", "--seed", "7", "--json"];
        args.push(p.to_str().unwrap());
        args.extend(plot_args);
        let out = capstan(&args);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    let (ta, tb) = (
        std::fs::read_to_string(&a).unwrap(),
        std::fs::read_to_string(&b).unwrap(),
    );
    assert_eq!(ta, tb, "same scenario and seed must give identical JSON");
    let v: serde_json::Value = serde_json::from_str(&ta).unwrap();
    assert_eq!(v["seed"], 7);
    let schemes = v["schemes"].as_array().unwrap();
    let names: Vec<_> = schemes
        .iter()
        .map(|s| s["name"].as_str().unwrap())
        .collect();
    assert_eq!(names, ["feedback", "feedforward", "adaptive", "mixed"]);
    for s in schemes {
        scheme_figures_agree(s, v["scenario"]["duration_s"].as_f64().unwrap());
    }
    // Figures 11-14 draw one scheme each, figure 15 all four.
    for (n, name) in names.iter().enumerate() {
        let fig = plots.join(format!("fig{}_{name}.png", 11 + n));
        let drawn: Vec<_> = scheme_pixels(&fig)
            .into_iter()
            .filter(|p| p.1 > 500)
            .collect();
        assert_eq!(drawn.len(), 1, "{}: {drawn:?}", fig.display());
        assert_eq!(drawn[0].0.name(), *name, "{}", fig.display());
    }
    assert_every_scheme_drawn(&plots.join("fig15_errors.png"));
}

#[test]
fn small_study_writes_every_cell_and_the_anova() {
    let (_dir, json) = temp("study.json");
    let out = capstan(&[
        "study",
        "--subjects",
        "4",
        "--trials",
        "1",
        "--json",
        json.to_str().unwrap(),
        "--plots",
        json.with_file_name("plots").to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_every_scheme_drawn(
        &json
            .with_file_name("plots")
            .join("fig16_study_boxplots.png"),
    );
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let cells = v["cells"].as_array().unwrap();
    assert_eq!(cells.len(), 4 * 3 * 4);
    assert!(cells.iter().all(|c| {
        c["period_mse_mm2"].as_array().unwrap().len() == 4
            && c["recovery_s"].as_array().unwrap().len() == 3
    }));
    // One summary per scheme and period; a recovery for each period a
    // change opens, its median never above its 90th percentile.
    let periods = v["periods"].as_array().unwrap();
    assert_eq!(periods.len(), 4 * 4);
    for p in periods {
        let of_cells: Vec<f64> = cells
            .iter()
            .filter(|c| c["scheme"] == p["scheme"])
            .map(|c| {
                c["period_mse_mm2"][p["period"].as_u64().unwrap() as usize]
                    .as_f64()
                    .unwrap()
            })
            .collect();
        assert_eq!(of_cells.len(), 4 * 3, "{p}");
        let mean = of_cells.iter().sum::<f64>() / of_cells.len() as f64;
        assert!(
            close(p["mean_mse_mm2"].as_f64().unwrap(), mean, 1e-9),
            "{p}: cells' mean {mean}"
        );
        let r = &p["recovery"];
        if p["period"] == 0 {
            assert!(r.is_null());
        } else {
            assert!(r["median_s"].as_f64().unwrap() <= r["p90_s"].as_f64().unwrap());
        }
    }
    let anova = v["anova"].as_array().unwrap();
    assert_eq!(anova.len(), 3);
    for a in anova {
        let effects: Vec<_> = a["effects"]
            .as_array()
            .unwrap()
            .iter()
            .map(|e| e["effect"].as_str().unwrap())
            .collect();
        assert_eq!(effects, ["endoscope", "controller", "interaction"]);
    }
}

/// An output that cannot be written is refused before the run that would
/// fill it, naming it: a long run is not lost at its end.
#[test]
fn an_unwritable_output_is_named_before_anything_runs() {
    let (_dir, file) = temp("not-a-folder");
    std::fs::write(&file, "a file, not a folder").unwrap();
    let inside = file.join("out.json");
    let inside = inside.to_str().unwrap();
    let plots = file.join("plots");
    let runs: [&[&str]; 4] = [
        &["study", "--json", inside],
        &["experiment", "--offline", "--json", inside],
        &[
            "experiment",
            "--offline",
            "--plots",
            plots.to_str().unwrap(),
        ],
        &["tune", "--out", inside],
    ];
    for args in runs {
        let out = capstan(args);
        assert!(!out.status.success(), "{args:?} succeeded");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains("not-a-folder"), "{args:?}: {err}");
        assert!(
            out.stdout.is_empty(),
            "{args:?} ran first: {}",
            String::from_utf8_lossy(&out.stdout)
        );
    }
    let (_dir, fresh) = temp("fresh.json");
    let out = capstan(&["experiment", "--offline", "--json", fresh.to_str().unwrap()]);
    assert!(out.status.success());
    assert!(std::fs::read_to_string(&fresh)
        .unwrap()
        .contains("\"schemes\""));
}

#[test]
fn experiment_without_a_mode_says_which_modes_exist() {
    let out = capstan(&["experiment"]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("--offline") && err.contains("--live"), "{err}");
}

#[test]
fn offline_calibration_file_runs_the_experiment_and_a_corrupt_one_is_named() {
    let (_dir, file) = temp("calibration.toml");
    let out = capstan(&["calibrate", "--offline", "--out", file.to_str().unwrap()]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = std::fs::read_to_string(&file).unwrap();
    assert!(text.contains("bench = \"offline\""), "{text}");
    let run = |path: &std::path::Path| {
        capstan(&[
            "experiment",
            "--offline",
            "--calibration",
            path.to_str().unwrap(),
        ])
    };
    let out = run(&file);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(String::from_utf8_lossy(&out.stdout).contains("mixed"));

    let (_dir, bad) = temp("bad-calibration.toml");
    std::fs::write(
        &bad,
        text.replacen("k_distal_n_per_m = ", "k_distal_n_per_m = -", 1),
    )
    .unwrap();
    let err = String::from_utf8_lossy(&run(&bad).stderr).into_owned();
    assert!(err.contains("dofs[0].capstan.k_distal_n_per_m"), "{err}");
    let (_dir, other) = temp("snare-calibration.toml");
    std::fs::write(
        &other,
        text.replace("tool = \"biopsy_forceps\"", "tool = \"snare\""),
    )
    .unwrap();
    let err = String::from_utf8_lossy(&run(&other).stderr).into_owned();
    assert!(err.contains("Snare"), "{err}");
    let out = capstan(&["calibrate", "--out", file.to_str().unwrap()]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("--live"));
}

/// A log of one 2 s run of the mixed scheme at 1 kHz, its output 0.1 mm
/// below the reference, written by the logger's own writer; chunks closed
/// every 100 messages as the logger closes them every second.
fn synthetic_log() -> Vec<u8> {
    synthetic_log_of(0..2000)
}

/// The milliseconds `ms` of [`synthetic_log`]'s run.
fn synthetic_log_of(ms: std::ops::Range<u64>) -> Vec<u8> {
    use mcap_log::{Channel, McapLog};
    const EPOCH_NS: u64 = 7_000_000_000;
    let topics = [
        msgs::service::TRUTH.name,
        msgs::service::REFERENCE.name,
        msgs::service::CONTROLLER_STATUS.name,
    ];
    let channels: Vec<Channel> = topics
        .iter()
        .map(|t| Channel {
            topic: (*t).into(),
            type_name: format!("{t}.v1"),
            schema_json: br#"{"type":"object"}"#.to_vec(),
        })
        .collect();
    let mut log = McapLog::create(std::io::Cursor::new(Vec::new()), &channels).unwrap();
    for k in ms {
        let (t_ns, m) = (EPOCH_NS + k * 1_000_000, k as f64 * 1e-6);
        let header = msgs::Header {
            seq: k,
            sample_time_ns: t_ns,
        };
        let truth = msgs::Truth {
            header,
            run_epoch_ns: EPOCH_NS,
            phi_l_rad: 1.0,
            chi_out_m: [m - 1e-4; 2],
            ..Default::default()
        };
        let reference = msgs::Reference {
            header,
            chi_ref_m: [m; 2],
            run_epoch_ns: EPOCH_NS,
            ..Default::default()
        };
        let status = msgs::ControllerStatus {
            header,
            scheme: 3,
            active: 1,
            ..Default::default()
        };
        let jsons = [
            serde_json::to_vec(&truth).unwrap(),
            serde_json::to_vec(&reference).unwrap(),
            serde_json::to_vec(&status).unwrap(),
        ];
        for (c, json) in jsons.iter().enumerate() {
            log.write(c, k, t_ns, t_ns, json).unwrap();
        }
        if k % 100 == 99 {
            log.flush().unwrap();
        }
    }
    log.finish().unwrap().into_inner()
}

#[test]
fn report_scores_a_log_says_when_it_is_cut_short_and_names_a_bad_one() {
    let (dir, path) = temp("run.mcap");
    let json = dir.join("report.json");
    let report = |path: &std::path::Path| {
        let (log, json) = (path.to_str().unwrap(), json.to_str().unwrap());
        capstan(&["report", log, "--duration", "2", "--json", json])
    };
    let bytes = synthetic_log();
    std::fs::write(&path, &bytes).unwrap();
    let out = report(&path);
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        stdout.contains("run 1 (mixed): 2000 truth samples, 100 % of 1 kHz, scored"),
        "{stdout}"
    );
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
    assert_eq!(v["logs"][0]["complete"], true);
    let m = &v["runs"][0]["metrics"];
    assert!((m["mse_mm2"].as_f64().unwrap() - 0.01).abs() < 1e-9, "{m}");
    assert!(
        (m["max_abs_error_mm"].as_f64().unwrap() - 0.1).abs() < 1e-9,
        "{m}"
    );

    // A logger killed mid-run: the chunks before the cut still count.
    std::fs::write(&path, &bytes[..bytes.len() / 2]).unwrap();
    let out = report(&path);
    let (stdout, stderr) = (
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr),
    );
    assert!(out.status.success(), "{stderr}");
    assert!(stderr.contains("cut short"), "{stderr}");
    assert!(stdout.contains("not scored: logged to"), "{stdout}");

    // A logger restarted mid-run: its two files are read as one.
    let (first, second) = (dir.join("first.mcap"), dir.join("second.mcap"));
    std::fs::write(&first, synthetic_log_of(0..1000)).unwrap();
    std::fs::write(&second, synthetic_log_of(1000..2000)).unwrap();
    let both = [second.to_str().unwrap(), first.to_str().unwrap()];
    let out = capstan(&["report", both[0], both[1], "--duration", "2"]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        stdout.contains("run 1 (mixed): 2000 truth samples, 100 % of 1 kHz, scored"),
        "{stdout}"
    );

    std::fs::write(&path, b"not a log").unwrap();
    let out = report(&path);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        stderr.contains("run.mcap: not a readable MCAP log"),
        "{stderr}"
    );
    assert!(!stderr.contains("panicked"), "{stderr}");
}

#[test]
fn replay_publishes_a_log_again_with_its_stamps_moved_to_now_and_not_beside_live_services() {
    let (_dir, path) = temp("replay.mcap");
    std::fs::write(&path, synthetic_log()).unwrap();
    let log = path.to_str().unwrap();
    let name = format!("replay{}", std::process::id());
    let domain = node::Domain::new(&name).unwrap();
    let node = node::open_node(&domain, "test-replay").unwrap();
    let mut truth = tap::open(&node, "truth/state", tap::Open::OrCreate).unwrap();
    let before_ns = node::monotonic_ns();
    // Received while the replay runs: its samples leave with it.
    let child = Command::new(env!("CARGO_BIN_EXE_capstan"))
        .args(["replay", log, "--domain", &name, "--speed", "4"])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let mut got = vec![];
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(60);
    let mut receive = |got: &mut Vec<msgs::Truth>| {
        truth
            .drain(&mut |r| got.push(serde_json::from_slice::<msgs::Truth>(r.json).unwrap()))
            .unwrap()
    };
    while got.len() < 2000 && std::time::Instant::now() < deadline {
        if receive(&mut got) == 0 {
            std::thread::sleep(std::time::Duration::from_micros(200));
        }
    }
    let out = child.wait_with_output().unwrap();
    let after_ns = node::monotonic_ns();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        stdout.contains("capstan/truth/state: 2000 sent\n"),
        "{stdout}"
    );
    // Each moved by the same offset, which put the log's first stamp at
    // the replay's start (the subscriber may miss some on a busy machine).
    assert!(got.len() > 1000, "{} of 2000 received", got.len());
    let logged_ns = |t: &msgs::Truth| 7_000_000_000 + t.header.seq * 1_000_000;
    let shift = got[0].header.sample_time_ns - logged_ns(&got[0]);
    assert!((before_ns - 7_000_000_000..after_ns - 7_000_000_000).contains(&shift));
    for t in &got {
        assert_eq!(t.header.sample_time_ns - logged_ns(t), shift, "{t:?}");
        assert_eq!(t.run_epoch_ns, 7_000_000_000 + shift, "{t:?}");
        let m = t.header.seq as f64 * 1e-6 - 1e-4;
        assert_eq!(t.chi_out_m, [m, m]);
    }

    // Beside a live service, refused.
    for service in ["motor-io", "change-detector"] {
        let busy = format!("busy{service}{}", std::process::id());
        let _service = node::open_node(&node::Domain::new(&busy).unwrap(), service).unwrap();
        let out = capstan(&["replay", log, "--domain", &busy]);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success());
        let running = format!("{service} is running there");
        assert!(stderr.contains(&running), "{stderr}");
    }
    for (flag, value, expected) in [
        ("--speed", "0", "--speed 0: expected above 0"),
        ("--topic", "motor/states", "unknown topic \"motor/states\""),
    ] {
        let out = capstan(&["replay", log, "--domain", &name, flag, value]);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(
            !out.status.success() && stderr.contains(expected),
            "{stderr}"
        );
    }
}
