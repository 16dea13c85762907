//! `pinna batch slurm` on a real scheduler (issue 19): a single-node Slurm started by
//! `scripts/slurm_local.sh`, a plan of 3 individuals (phantoms of different seeds and
//! bending amplitudes) × 2 cycles, the job array and the collect job it queues
//! (afterok). The Slurm `batch_summary.json` must equal a local
//! `batch run` + `collect` on 2 threads byte for byte, although the shards run on 1
//! CPU (and the resubmitted one on 2); an injected failing shard leaves collect not
//! run and is shown FAILED by the scheduler (`scontrol show job`, the completion log, and
//! `sacct --completion`, which reads that log: there is no slurmdbd); resubmitting that
//! shard alone completes the batch.
//!
//! The test fails where Slurm cannot start (scripts/setup.sh installs it); set
//! `PINNA_SKIP_SLURM=1` to skip it where no Slurm can be installed (README).

mod common;
use common::pinna;

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

fn script() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../scripts/slurm_local.sh")
}

/// A running single-node cluster; stopped (nothing left running) when dropped.
struct Cluster {
    dir: PathBuf,
    conf: PathBuf,
}

impl Cluster {
    fn start(dir: PathBuf) -> Self {
        let o = Command::new("bash")
            .arg(script())
            .arg("start")
            .arg(&dir)
            .output()
            .expect("running scripts/slurm_local.sh");
        assert!(
            o.status.success(),
            "the local Slurm cluster did not start (scripts/slurm_local.sh start; set \
             PINNA_SKIP_SLURM=1 to skip this test where Slurm cannot be installed):\n{}{}",
            String::from_utf8_lossy(&o.stdout),
            String::from_utf8_lossy(&o.stderr)
        );
        let conf = dir.join("slurm.conf");
        Cluster { dir, conf }
    }

    fn cmd(&self, program: &str) -> Command {
        let mut c = Command::new(program);
        c.env("SLURM_CONF", &self.conf);
        c
    }

    /// Runs a Slurm client command, which must succeed; its stdout.
    fn run(&self, program: &str, args: &[&str]) -> String {
        let o = self.cmd(program).args(args).output().unwrap();
        assert!(
            o.status.success(),
            "{program} {args:?}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        String::from_utf8_lossy(&o.stdout).into_owned()
    }

    /// Waits until the queue is empty (every job finished, failed or cancelled).
    fn wait_idle(&self, limit: Duration) {
        let t = Instant::now();
        loop {
            let q = self.run("squeue", &["-h", "-o", "%i %T %r"]);
            if q.trim().is_empty() {
                return;
            }
            assert!(
                t.elapsed() < limit,
                "jobs still queued after {limit:?}:\n{q}\n{}",
                self.logs()
            );
            std::thread::sleep(Duration::from_millis(500));
        }
    }

    /// `JobState` of a job (`scontrol show job`, finished jobs are kept for an hour).
    fn state(&self, id: &str) -> String {
        let s = self.run("scontrol", &["show", "job", id]);
        s.split_whitespace()
            .find_map(|w| w.strip_prefix("JobState="))
            .unwrap_or("?")
            .to_string()
    }

    /// The plain job id of an array task `ARRAY_TASK` (`scontrol show job`).
    fn job_id(&self, id: &str) -> String {
        let s = self.run("scontrol", &["show", "job", id]);
        s.split_whitespace()
            .find_map(|w| w.strip_prefix("JobId="))
            .unwrap_or_else(|| panic!("no JobId for {id}:\n{s}"))
            .to_string()
    }

    /// `sacct --completion` (the job completion log, `jobcomp/filetxt`: the cluster has
    /// no slurmdbd) for one plain job id: `jobid|jobname|state|exitcode`.
    fn sacct(&self, job_id: &str) -> String {
        self.run(
            "sacct",
            &[
                "--completion",
                "-j",
                job_id,
                "-n",
                "-P",
                "-o",
                "jobid,jobname,state,exitcode",
            ],
        )
        .trim()
        .to_string()
    }

    fn logs(&self) -> String {
        let mut s = String::new();
        for f in ["log/slurmctld.log", "log/slurmd.log"] {
            let text = std::fs::read_to_string(self.dir.join(f)).unwrap_or_default();
            let tail: Vec<&str> = text.lines().rev().take(15).collect();
            s.push_str(&format!("--- {f}\n"));
            for l in tail.iter().rev() {
                s.push_str(l);
                s.push('\n');
            }
        }
        s
    }
}

impl Drop for Cluster {
    fn drop(&mut self) {
        let _ = Command::new("bash")
            .arg(script())
            .arg("stop")
            .arg(&self.dir)
            .status();
    }
}

/// 3 individuals (phantom seeds 1–3, bending amplitudes 0.5, 0.75 and 1: `pinna phantom
/// --deformation-scale`) × 2 cycles (pixel noise 1 and 2 px on the same CT), one
/// observed frame each, in `dir`, and their `batch.toml`. The phantoms have 3 instants
/// and the observed frame is the middle one, where the bending is largest (a(t) = 0 at
/// the first and last instant); it is also the fit's reference frame.
fn batch_folder(dir: &Path) {
    let mut toml = String::from(
        "[fit]\nantitragus_top_mm = 5.0\ntheta_count = 24\nreference_frame = 1\n[acoustics]\nfrequencies_khz = [60, 80]\nnodes_per_wavelength = 4\ndirection_step_deg = 30\n[output]\ndir = \"out\"\n",
    );
    let mut tips = Vec::new();
    for (seed, scale) in [(1, "0.5"), (2, "0.75"), (3, "1")] {
        for (c, noise) in [(1, "1"), (2, "2")] {
            let ph = dir.join(format!("bat{seed}/c{c}"));
            let o = pinna()
                .args(["phantom", "--voxel-mm", "0.4", "--instants", "3", "--json"])
                .args(["--seed", &seed.to_string(), "--noise-px", noise])
                .args(["--deformation-scale", scale, "--out"])
                .arg(&ph)
                .output()
                .unwrap();
            assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
            let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
            tips.push(j["max_tip_displacement_m"].as_f64().unwrap());
            let obs = std::fs::read_to_string(ph.join("observations.csv")).unwrap();
            let kept: Vec<&str> = obs
                .lines()
                .enumerate()
                .filter(|(i, l)| *i == 0 || l.starts_with("1,"))
                .map(|(_, l)| l)
                .collect();
            std::fs::write(ph.join("obs1.csv"), kept.join("\n") + "\n").unwrap();
            toml.push_str(&format!(
                "[[cycle]]\nindividual = \"bat{seed}\"\nname = \"c{c}\"\n[cycle.input]\nct = \"bat{seed}/c1/ct.h5\"\ncalibration = \"bat{seed}/c{c}/calibration.json\"\nobservations = \"bat{seed}/c{c}/obs1.csv\"\ncorrespondence = \"bat{seed}/c{c}/correspondence.csv\"\near_canal_mm = [0.0, 0.0, 2.0]\n"
            ));
        }
    }
    // The individuals differ in how far the ear bends (cycle 1 of each).
    assert!(
        tips[0] < tips[2] && tips[2] < tips[4],
        "tip displacements {tips:?}"
    );
    std::fs::write(dir.join("batch.toml"), toml).unwrap();
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        let target = to.join(e.file_name());
        if e.file_type().unwrap().is_dir() {
            copy_dir(&e.path(), &target);
        } else {
            std::fs::copy(e.path(), target).unwrap();
        }
    }
}

fn ok(c: &mut Command) -> String {
    let o = c.output().unwrap();
    assert!(
        o.status.success(),
        "{c:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8_lossy(&o.stdout).into_owned()
}

#[test]
fn slurm_array_and_collect_equal_a_local_run_and_a_failed_shard_can_be_rerun() {
    if std::env::var("PINNA_SKIP_SLURM").as_deref() == Ok("1") {
        eprintln!("PINNA_SKIP_SLURM=1: the Slurm end-to-end test is skipped");
        return;
    }
    let root_tmp = tempfile::Builder::new()
        .prefix("pinna-slurm-")
        .tempdir()
        .unwrap();
    let root = root_tmp.path().join("slurm");
    std::fs::create_dir_all(&root).unwrap();
    let cluster = Cluster::start(root.join("cluster"));

    let data = root.join("data");
    batch_folder(&data);
    let (local, remote) = (root.join("local"), root.join("slurm"));
    copy_dir(&data, &local);
    copy_dir(&data, &remote);

    // Local reference: the whole plan on 2 threads.
    let t = Instant::now();
    for sub in ["run", "collect"] {
        ok(pinna()
            .current_dir(&local)
            .env("RAYON_NUM_THREADS", "2")
            .args(["batch", sub, "--quiet", "--config", "batch.toml"]));
    }
    eprintln!(
        "local batch run + collect: {:.1} s",
        t.elapsed().as_secs_f64()
    );
    let want = std::fs::read(local.join("out/batch_summary.json")).unwrap();

    // The script, written in the batch folder; paths in it are relative to it.
    ok(pinna().current_dir(&remote).args([
        "batch",
        "slurm",
        "--config",
        "batch.toml",
        "--shards",
        "3",
        "--cpus",
        "1",
        "--partition",
        "local",
        "--output",
        "batch.sbatch",
    ]));
    let text = std::fs::read_to_string(remote.join("batch.sbatch")).unwrap();
    for want in [
        "#SBATCH --array=0-2",
        "#SBATCH --cpus-per-task=1",
        "#SBATCH --partition=local",
        "#SBATCH --output=slurm-logs/shard-%a-job%A.out",
        "CONFIG='batch.toml'",
    ] {
        assert!(text.contains(want), "`{want}` not in the script:\n{text}");
    }
    assert!(text.contains("#SBATCH --mem=") && text.contains("#SBATCH --time="));
    assert!(
        !text.contains(root.to_str().unwrap()),
        "the script names an absolute path of this machine:\n{text}"
    );

    // The script moves with the data: submit a moved copy.
    let moved = root.join("moved");
    std::fs::rename(&remote, &moved).unwrap();
    let remote = moved;

    // 1. Shard 1 fails (a `pinna` that exits 7 for it): collect must not run.
    let real = env!("CARGO_BIN_EXE_pinna");
    let failing = root.join("pinna-failing-shard-1");
    std::fs::write(
        &failing,
        format!(
            "#!/bin/bash\ncase \"$*\" in *\"--shard 1/3\"*) echo injected failure >&2; exit 7;; esac\nexec {real} \"$@\"\n"
        ),
    )
    .unwrap();
    Command::new("chmod")
        .arg("+x")
        .arg(&failing)
        .status()
        .unwrap();
    let t = Instant::now();
    let array = cluster
        .cmd("sbatch")
        .current_dir(&remote)
        .env("PINNA", &failing)
        .args(["--parsable", "batch.sbatch"])
        .output()
        .unwrap();
    assert!(
        array.status.success(),
        "sbatch: {}",
        String::from_utf8_lossy(&array.stderr)
    );
    let array = String::from_utf8_lossy(&array.stdout).trim().to_string();
    cluster.wait_idle(Duration::from_secs(240));
    eprintln!(
        "Slurm array with a failing shard: {:.1} s",
        t.elapsed().as_secs_f64()
    );
    for (task, want_state) in [(0, "COMPLETED"), (1, "FAILED"), (2, "COMPLETED")] {
        assert_eq!(
            cluster.state(&format!("{array}_{task}")),
            want_state,
            "array task {task}\n{}",
            cluster.logs()
        );
    }
    let jobs = std::fs::read_to_string(cluster.dir.join("jobcomp.txt")).unwrap_or_default();
    let collect_line = jobs
        .lines()
        .find(|l| l.contains("Name=pinna-collect"))
        .unwrap_or_else(|| panic!("no collect job in the completion log:\n{jobs}"));
    assert!(
        collect_line.contains("JobState=CANCELLED"),
        "the collect job ran although a shard failed: {collect_line}"
    );
    assert!(jobs
        .lines()
        .any(|l| l.contains(&format!("ArrayJobId={array} ArrayTaskId=1"))
            && l.contains("JobState=FAILED")));
    // sacct shows the failed shard (and its exit code 7) from the completion log.
    let failed = cluster.job_id(&format!("{array}_1"));
    assert_eq!(
        cluster.sacct(&failed),
        format!("{failed}|pinna-batch|FAILED|7:0"),
        "sacct --completion for array task {array}_1"
    );
    let done = cluster.job_id(&format!("{array}_0"));
    assert_eq!(
        cluster.sacct(&done),
        format!("{done}|pinna-batch|COMPLETED|0:0")
    );
    assert!(
        !remote.join("out/batch_summary.json").exists(),
        "collect ran although a shard failed"
    );
    let log = std::fs::read_to_string(remote.join(format!("slurm-logs/shard-1-job{array}.out")))
        .unwrap_or_default();
    assert!(log.contains("injected failure"), "shard 1's log: {log}");

    // 2. Resubmit shard 1 alone (on 2 CPUs this time): it queues collect, which completes.
    let t = Instant::now();
    let again = cluster
        .cmd("sbatch")
        .current_dir(&remote)
        .env("PINNA", real)
        .args([
            "--parsable",
            "--array=1",
            "--cpus-per-task=2",
            "batch.sbatch",
        ])
        .output()
        .unwrap();
    assert!(again.status.success());
    let again = String::from_utf8_lossy(&again.stdout).trim().to_string();
    cluster.wait_idle(Duration::from_secs(240));
    eprintln!(
        "resubmitted shard 1 + collect: {:.1} s",
        t.elapsed().as_secs_f64()
    );
    assert_eq!(cluster.state(&format!("{again}_1")), "COMPLETED");
    let got = std::fs::read(remote.join("out/batch_summary.json")).unwrap_or_else(|e| {
        panic!(
            "no batch_summary.json after the resubmission ({e}):\n{}",
            cluster.logs()
        )
    });
    assert!(
        got == want,
        "Slurm (1- and 2-CPU shards) and local (2 threads) batch summaries differ"
    );
    let summary: serde_json::Value = serde_json::from_slice(&got).unwrap();
    assert_eq!(summary["pooled"]["shapes"], 6);
    assert_eq!(summary["individuals"].as_object().unwrap().len(), 3);
    drop(cluster);
    let _ = std::fs::remove_dir_all(&root);
}
