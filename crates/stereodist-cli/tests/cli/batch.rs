//! `stereodist batch`: results equal to `measure` and `depth`, manifests in both
//! formats, failures kept to their item, reruns, and shards from the schedulers'
//! environment variables (simulated: N processes side by side).

use super::{demo, json, markers, ok, path_str, stereodist, text, textured, TempDir};
use serde_json::Value;
use std::collections::BTreeSet;
use std::path::Path;
use std::process::{Command, Output};

/// A textured pair `NAME_left.png` / `NAME_right.png` with disparity `shift` px.
fn pair(dir: &TempDir, name: &str, shift: u32) {
    textured(96, 64, 0)
        .save(dir.path(&format!("{name}_left.png")))
        .unwrap();
    textured(96, 64, shift)
        .save(dir.path(&format!("{name}_right.png")))
        .unwrap();
}

fn item(id: &str, name: &str, extra: &str) -> String {
    format!(
        r#"{{"id": "{id}", "left": "{name}_left.png", "right": "{name}_right.png", "baseline": "0.1m", "focal_px": 100{extra}}}"#
    )
}

fn batch(args: &[&str], env: &[(&str, &str)]) -> Output {
    let mut c = Command::new(env!("CARGO_BIN_EXE_stereodist"));
    c.arg("batch").args(args);
    for k in [
        "JOB_COMPLETION_INDEX",
        "SLURM_ARRAY_TASK_ID",
        "SLURM_ARRAY_TASK_MIN",
        "SLURM_ARRAY_TASK_COUNT",
    ] {
        c.env_remove(k);
    }
    c.envs(env.iter().copied());
    c.output().expect("the binary runs")
}

/// The status lines and the summary of a run.
fn lines(out: &Output) -> (Vec<Value>, Value) {
    let mut v: Vec<Value> = text(&out.stdout).lines().map(json).collect();
    let summary = v.pop().expect("a summary line");
    assert!(summary.get("summary").is_some(), "{summary}");
    (v, summary)
}

fn result(out: &Path, id: &str) -> Value {
    json(&std::fs::read_to_string(out.join(format!("{id}.json"))).unwrap())
}

fn statuses(lines: &[Value]) -> Vec<(String, String)> {
    let mut v: Vec<(String, String)> = lines
        .iter()
        .map(|l| {
            (
                l["id"].as_str().unwrap().to_string(),
                l["status"].as_str().unwrap().to_string(),
            )
        })
        .collect();
    v.sort();
    v
}

#[test]
fn batch_results_are_those_of_measure_and_depth() {
    let dir = TempDir::new("batch-same");
    pair(&dir, "a", 5);
    let d = demo();
    let ms = markers();
    let points: Vec<String> = ms
        .iter()
        .map(|m| format!("[{}, {}, \"{} m\"]", m.left_px.0, m.left_px.1, m.distance_m))
        .collect();
    let manifest = [
        item(
            "small",
            "a",
            r#", "points": [[48, 32], [60, 20, "corner"]], "depth": {"max_disp": 16, "ply": true}"#,
        ),
        format!(
            r#"{{"id": "demo", "left": "{}", "right": "{}", "baseline": "0.2m", "hfov": "50deg", "points": [{}]}}"#,
            d.left(),
            d.right(),
            points.join(", ")
        ),
    ]
    .join("\n");
    std::fs::write(dir.path("m.jsonl"), manifest).unwrap();
    let out = dir.path("out");
    let run = batch(
        &[path_str(&dir.path("m.jsonl")), "--out", path_str(&out)],
        &[],
    );
    assert_eq!(run.status.code(), Some(0), "{}", text(&run.stderr));
    let (l, summary) = lines(&run);
    assert_eq!(
        statuses(&l),
        [
            ("demo".into(), "done".into()),
            ("small".into(), "done".into())
        ]
    );
    assert_eq!(summary["summary"]["done"], 2);

    // The same points through `measure`: the very same objects.
    let (left, right) = (dir.path("a_left.png"), dir.path("a_right.png"));
    let cli = json(&ok(&[
        "measure",
        path_str(&left),
        path_str(&right),
        "--baseline",
        "0.1m",
        "--focal-px",
        "100",
        "--at",
        "48,32",
        "--at",
        "60,20",
        "--format",
        "json",
    ]));
    let small = result(&out, "small");
    let mut got = small["measurements"].clone();
    got[1]["label"] = Value::Null;
    assert_eq!(got, cli);
    assert_eq!(small["status"], "done");
    assert_eq!(small["error"], Value::Null);

    // The depth files, byte for byte those of `depth`.
    let depth_dir = dir.path("depth");
    let ply = dir.path("cloud.ply");
    ok(&[
        "depth",
        path_str(&left),
        path_str(&right),
        "--baseline",
        "0.1m",
        "--focal-px",
        "100",
        "--max-disp",
        "16",
        "-o",
        path_str(&depth_dir),
        "--ply",
        path_str(&ply),
    ]);
    let files = small["files"].as_object().unwrap();
    assert_eq!(files.len(), 7, "{files:?}");
    for (name, rel) in files {
        let ours = std::fs::read(out.join(rel.as_str().unwrap())).unwrap();
        let theirs = if name == "cloud.ply" {
            std::fs::read(&ply).unwrap()
        } else {
            std::fs::read(depth_dir.join(name)).unwrap()
        };
        assert!(ours == theirs, "{name} differs from depth's");
        assert!(rel.as_str().unwrap().starts_with("small/"), "{rel}");
    }

    // The demo's markers at their distances, labels kept.
    let demo_ms = result(&out, "demo")["measurements"].clone();
    for (m, want) in demo_ms.as_array().unwrap().iter().zip(&ms) {
        assert_eq!(m["status"], "ok", "{m}");
        let z = m["distance_m"].as_f64().unwrap();
        assert!((z - want.distance_m).abs() < 0.01 * want.distance_m, "{z}");
        assert_eq!(m["label"], format!("{} m", want.distance_m));
    }
    // No temporary file is left behind.
    let leftovers: Vec<_> = std::fs::read_dir(&out)
        .unwrap()
        .flatten()
        .filter(|e| e.file_name().to_string_lossy().starts_with('.'))
        .collect();
    assert!(leftovers.is_empty(), "{leftovers:?}");
}

#[test]
fn a_csv_manifest_gives_what_the_json_lines_give() {
    let dir = TempDir::new("batch-csv");
    pair(&dir, "a", 5);
    std::fs::write(dir.path("pts.csv"), "x,y,label\n48,32,middle\n").unwrap();
    std::fs::write(
        dir.path("m.jsonl"),
        item(
            "a",
            "a",
            r#", "points": [[30, 30]], "method": "window", "align": false"#,
        ) + "\n"
            + &item("b", "a", r#", "points_file": "pts.csv", "max_disp": 20"#),
    )
    .unwrap();
    std::fs::write(
        dir.path("m.csv"),
        "id,left,right,baseline,focal_px,points,points_file,method,max_disp,align\n\
         a,a_left.png,a_right.png,0.1m,100,\"[[30, 30]]\",,window,,false\n\
         # a comment line\n\
         b,a_left.png,a_right.png,0.1m,100,,pts.csv,,20,\n",
    )
    .unwrap();
    let (j, c) = (dir.path("json"), dir.path("csv"));
    for (m, out) in [("m.jsonl", &j), ("m.csv", &c)] {
        let run = batch(&[path_str(&dir.path(m)), "--out", path_str(out)], &[]);
        assert_eq!(run.status.code(), Some(0), "{m}: {}", text(&run.stdout));
    }
    for id in ["a", "b"] {
        let (a, b) = (result(&j, id), result(&c, id));
        assert_eq!(a["status"], "done");
        assert_eq!(a, b, "{id}");
    }
    assert_eq!(result(&j, "a")["measurements"][0]["method"], "window/zncc");
    assert_eq!(result(&j, "b")["measurements"][0]["label"], "middle");
}

#[test]
fn a_bad_item_fails_alone_and_reruns_skip_what_is_done() {
    let dir = TempDir::new("batch-bad-item");
    pair(&dir, "a", 5);
    let manifest = [
        item("good", "a", r#", "points": [[48, 32]]"#),
        r#"{"id": "missing", "left": "nope.png", "right": "a_right.png", "baseline": "0.1m", "focal_px": 100, "points": [[48, 32]]}"#.to_string(),
        item("no-unit", "a", r#", "points": [[48, 32]]"#).replace("0.1m", "0.1"),
        item("outside", "a", r#", "points": [[500, 32]]"#),
        item("typo", "a", r#", "points": [[48, 32]], "basline": "1m""#),
        item("idle", "a", ""),
    ]
    .join("\n");
    std::fs::write(dir.path("m.jsonl"), manifest).unwrap();
    let (m, out) = (dir.path("m.jsonl"), dir.path("out"));
    let args = [path_str(&m), "--out", path_str(&out)];
    let run = batch(&args, &[]);
    assert_eq!(run.status.code(), Some(3), "{}", text(&run.stderr));
    assert!(!text(&run.stderr).contains("panicked"));
    let (l, summary) = lines(&run);
    assert_eq!(l.len(), 6);
    assert_eq!(summary["summary"]["failed"], 5);
    assert_eq!(summary["summary"]["done"], 1);
    for (id, needle) in [
        ("missing", "nope.png"),
        ("no-unit", "a unit is required"),
        ("outside", "500"),
        ("typo", "unknown field \"basline\""),
        ("idle", "nothing to do"),
    ] {
        let r = result(&out, id);
        assert_eq!(r["status"], "failed", "{id}");
        let e = r["error"].as_str().unwrap();
        assert!(e.contains(needle), "{id}: {e}");
        assert!(!e.contains('\n'), "{e}");
        assert_eq!(r["measurements"], serde_json::json!([]));
    }
    assert_eq!(result(&out, "good")["status"], "done");

    // A rerun skips the done item and tries the failed ones again.
    let rerun = batch(&args, &[]);
    assert_eq!(rerun.status.code(), Some(3));
    let (l, _) = lines(&rerun);
    let s = statuses(&l);
    assert!(s.contains(&("good".into(), "skipped".into())), "{s:?}");
    assert!(s.contains(&("missing".into(), "failed".into())), "{s:?}");
    // --force redoes it.
    let forced = batch(&[args[0], args[1], args[2], "--force"], &[]);
    let (l, _) = lines(&forced);
    assert!(statuses(&l).contains(&("good".into(), "done".into())));
}

#[test]
fn a_bad_manifest_or_shard_is_refused_before_anything_runs() {
    let dir = TempDir::new("batch-bad-manifest");
    pair(&dir, "a", 5);
    let good = item("a", "a", r#", "points": [[48, 32]]"#);
    let out = dir.path("out");
    for (name, manifest, needle) in [
        ("notjson.jsonl", format!("{good}\n{{oops"), "m:2: not JSON"),
        (
            "array.jsonl",
            format!("{good}\n[1, 2]"),
            "m:2: expected a JSON object",
        ),
        ("dup.jsonl", format!("{good}\n{good}"), "already used"),
        (
            "slash.jsonl",
            good.replace("\"a\", \"left\"", "\"a/x\", \"left\""),
            "not safe in a file name",
        ),
        (
            "noid.jsonl",
            good.replace("\"id\": \"a\", ", ""),
            "no \"id\"",
        ),
        ("empty.jsonl", String::new(), "no items"),
    ] {
        let path = dir.path(name);
        std::fs::write(&path, manifest).unwrap();
        let run = batch(&[path_str(&path), "--out", path_str(&out)], &[]);
        assert_eq!(run.status.code(), Some(2), "{name}");
        let e = text(&run.stderr);
        let needle = needle.replace("m:", &format!("{name}:"));
        assert!(
            e.starts_with("error: ") && e.contains(&needle),
            "{name}: {e}"
        );
        assert_eq!(e.lines().count(), 1, "{e}");
        assert!(!out.join("a.json").exists(), "{name}");
    }
    let m = dir.path("m.jsonl");
    std::fs::write(&m, &good).unwrap();
    for (args, env, needle) in [
        (
            vec!["--shard-index", "3", "--num-shards", "3"],
            vec![],
            "less than the number of shards",
        ),
        (vec!["--num-shards", "2"], vec![], "without a shard index"),
        (vec![], vec![("JOB_COMPLETION_INDEX", "1")], "--num-shards"),
        (
            vec![],
            vec![("SLURM_ARRAY_TASK_ID", "x")],
            "SLURM_ARRAY_TASK_ID=x",
        ),
        (vec!["--num-shards", "0"], vec![], "at least 1"),
    ] {
        let mut a = vec![path_str(&m), "--out", path_str(&out)];
        a.extend(args);
        let run = batch(&a, &env);
        assert_eq!(run.status.code(), Some(2), "{a:?}");
        assert!(text(&run.stderr).contains(needle), "{}", text(&run.stderr));
    }
    let run = batch(&["--out", path_str(&out)], &[]);
    assert_eq!(
        run.status.code(),
        Some(2),
        "no manifest: clap's usage error"
    );
    assert!(!out.join("a.json").exists());
}

/// N processes started side by side, each told its shard only by the environment, as
/// a Kubernetes Indexed Job or a Slurm job array tells it.
#[test]
fn shards_from_the_environment_are_disjoint_and_complete() {
    let dir = TempDir::new("batch-shards");
    pair(&dir, "a", 5);
    let ids: Vec<String> = (0..11).map(|k| format!("item{k:02}")).collect();
    let manifest: Vec<String> = ids
        .iter()
        .map(|id| item(id, "a", r#", "points": [[48, 32]], "method": "window""#))
        .collect();
    std::fs::write(dir.path("m.jsonl"), manifest.join("\n\n")).unwrap();
    let n = 3;
    for scheduler in ["kubernetes", "slurm"] {
        let out = dir.path(scheduler);
        let children: Vec<_> = (0..n)
            .map(|i| {
                let mut c = Command::new(env!("CARGO_BIN_EXE_stereodist"));
                c.args([
                    "batch",
                    path_str(&dir.path("m.jsonl")),
                    "--out",
                    path_str(&out),
                ]);
                for k in [
                    "JOB_COMPLETION_INDEX",
                    "SLURM_ARRAY_TASK_ID",
                    "SLURM_ARRAY_TASK_MIN",
                    "SLURM_ARRAY_TASK_COUNT",
                ] {
                    c.env_remove(k);
                }
                if scheduler == "kubernetes" {
                    c.env("JOB_COMPLETION_INDEX", i.to_string())
                        .args(["--num-shards", &n.to_string()]);
                } else {
                    // `sbatch --array=1-3`: ids from 1, the count from Slurm.
                    c.env("SLURM_ARRAY_TASK_ID", (i + 1).to_string())
                        .env("SLURM_ARRAY_TASK_MIN", "1")
                        .env("SLURM_ARRAY_TASK_COUNT", n.to_string());
                }
                c.stdout(std::process::Stdio::piped())
                    .stderr(std::process::Stdio::piped())
                    .spawn()
                    .unwrap()
            })
            .collect();
        let mut seen = BTreeSet::new();
        for (i, child) in children.into_iter().enumerate() {
            let run = child.wait_with_output().unwrap();
            assert_eq!(run.status.code(), Some(0), "{}", text(&run.stderr));
            let (l, summary) = lines(&run);
            assert_eq!(summary["summary"]["shard_index"], i);
            assert_eq!(summary["summary"]["num_shards"], n);
            for line in &l {
                let id = line["id"].as_str().unwrap().to_string();
                let k: usize = id[4..].parse().unwrap();
                assert_eq!(k % n, i, "{scheduler}: {id} in shard {i}");
                assert!(seen.insert(id.clone()), "{scheduler}: {id} done twice");
                assert_eq!(line["status"], "done");
            }
        }
        let all: BTreeSet<String> = ids.iter().cloned().collect();
        assert_eq!(seen, all, "{scheduler}");
        for id in &ids {
            assert_eq!(result(&out, id)["status"], "done");
        }
    }
}

#[test]
fn frames_of_two_folders_are_paired_by_name() {
    let dir = TempDir::new("batch-folders");
    let (l, r) = (dir.path("image_2"), dir.path("image_3"));
    std::fs::create_dir_all(&l).unwrap();
    std::fs::create_dir_all(&r).unwrap();
    for k in 0..2 {
        textured(96, 64, 0)
            .save(l.join(format!("{k:06}_10.png")))
            .unwrap();
    }
    textured(96, 64, 4).save(r.join("000000_10.png")).unwrap();
    std::fs::write(l.join("notes.txt"), "not a frame").unwrap();
    let out = dir.path("out");
    let run = batch(
        &[
            "--from-folders",
            path_str(&l),
            path_str(&r),
            "--out",
            path_str(&out),
            "--baseline",
            "0.1m",
            "--focal-px",
            "100",
            "--depth",
            "--max-disp",
            "16",
            "--at",
            "48,32",
        ],
        &[],
    );
    assert_eq!(run.status.code(), Some(3), "{}", text(&run.stderr));
    let (lines, _) = lines(&run);
    assert_eq!(
        statuses(&lines),
        [
            ("000000_10".into(), "done".into()),
            ("000001_10".into(), "failed".into())
        ]
    );
    let done = result(&out, "000000_10");
    let d = done["measurements"][0]["disparity_px"].as_f64().unwrap();
    assert!((d - 4.0).abs() < 0.1, "{d}");
    assert!(out.join("000000_10/depth.pfm").is_file());
    assert!(result(&out, "000001_10")["error"]
        .as_str()
        .unwrap()
        .contains("000001_10.png"));
    assert!(!stereodist(&["batch", "--help"]).stdout.is_empty());
}

#[test]
fn batch_boxes_are_those_of_measure_box() {
    let dir = TempDir::new("batch-boxes");
    let d = demo();
    let (x, y) = markers()[0].left_px;
    let b = [x - 20.0, y - 20.0, x + 20.0, y + 20.0];
    let manifest = format!(
        r#"{{"id": "boxes", "left": "{}", "right": "{}", "baseline": "0.2m", "hfov": "50deg", "boxes": [[{}, {}, {}, {}]]}}
{{"id": "bad", "left": "{}", "right": "{}", "baseline": "0.2m", "hfov": "50deg", "boxes": [[5, 5, 1]]}}"#,
        d.left(),
        d.right(),
        b[0],
        b[1],
        b[2],
        b[3],
        d.left(),
        d.right()
    );
    std::fs::write(dir.path("m.jsonl"), manifest).unwrap();
    let out = dir.path("out");
    let run = batch(
        &[path_str(&dir.path("m.jsonl")), "--out", path_str(&out)],
        &[],
    );
    // One item failed (a box of three numbers), the other is done.
    assert_eq!(run.status.code(), Some(3), "{}", text(&run.stderr));
    let bad = result(&out, "bad");
    assert_eq!(bad["status"], "failed");
    assert!(bad["error"].as_str().unwrap().contains("box 0"), "{bad}");
    let got = result(&out, "boxes");
    assert_eq!(got["status"], "done", "{got}");
    let spec = format!("{},{},{},{}", b[0], b[1], b[2], b[3]);
    let cli = json(&ok(&[
        "measure",
        &d.left(),
        &d.right(),
        "--baseline",
        "0.2m",
        "--hfov",
        "50deg",
        "--box",
        &spec,
        "--format",
        "json",
    ]));
    assert_eq!(got["measurements"], cli, "{got}");
    assert_eq!(cli[0]["box"][0], b[0]);
    assert_eq!(cli[0]["status"], "ok", "{cli}");
}

/// `known_distance` / `known_length` / `far_at` solve an item's baseline as the flags
/// do for `measure`: the same objects, the solution also in the item's JSON.
#[test]
fn batch_references_solve_as_measure_does() {
    let dir = TempDir::new("batch-known");
    let d = demo();
    let others = &markers()[1..];
    let points: Vec<String> = others
        .iter()
        .map(|m| format!("[{}, {}]", m.left_px.0, m.left_px.1))
        .collect();
    let demo_item = |id: &str, extra: &str| {
        format!(
            r#"{{"id": "{id}", "left": "{}", "right": "{}", "hfov": "50deg", "points": [{}]{extra}}}"#,
            d.left(),
            d.right(),
            points.join(", ")
        )
    };
    let manifest = [
        demo_item("dist", r#", "known_distance": "330,602=9.986m""#),
        demo_item("len", r#", "known_length": ["230,602:430,602=1.1658m"]"#),
        demo_item("no-unit", r#", "known_distance": "330,602=10""#),
        demo_item("far-only", r#", "far_at": "1000,200""#),
    ]
    .join("\n");
    std::fs::write(dir.path("m.jsonl"), manifest).unwrap();
    let out = dir.path("out");
    let run = batch(
        &[path_str(&dir.path("m.jsonl")), "--out", path_str(&out)],
        &[],
    );
    assert_eq!(run.status.code(), Some(3), "{}", text(&run.stderr));
    let (l, _) = lines(&run);
    assert_eq!(
        statuses(&l),
        [
            ("dist".into(), "done".into()),
            ("far-only".into(), "failed".into()),
            ("len".into(), "done".into()),
            ("no-unit".into(), "failed".into()),
        ]
    );
    for (id, flag, value) in [
        ("dist", "--known-distance", "330,602=9.986m"),
        ("len", "--known-length", "230,602:430,602=1.1658m"),
    ] {
        let (l, r) = (d.left(), d.right());
        let mut args = vec!["measure", l.as_str(), r.as_str(), "--hfov", "50deg"];
        let ats: Vec<String> = others
            .iter()
            .flat_map(|m| ["--at".into(), format!("{},{}", m.left_px.0, m.left_px.1)])
            .collect();
        args.extend(ats.iter().map(String::as_str));
        args.extend([flag, value, "--format", "json"]);
        let cli = json(&ok(&args));
        let item = result(&out, id);
        assert_eq!(item["measurements"], cli, "{id}");
        assert_eq!(item["solved"], cli[0]["solved"], "{id}");
        assert!(item["solved"]["baseline_sigma_m"].as_f64().unwrap() < 0.01);
        let notes = item["notes"].to_string();
        assert!(notes.contains("solved from 1 known reference"), "{notes}");
    }
    for (id, needles) in [
        ("no-unit", ["\"known_distance\"", "unit"]),
        ("far-only", ["point at infinity", "no scale"]),
    ] {
        let e = result(&out, id)["error"].as_str().unwrap().to_string();
        for n in needles {
            assert!(e.contains(n), "{id}: {e}");
        }
    }
}
