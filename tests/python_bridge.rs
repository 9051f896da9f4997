//! The harness with the Python bridge: registry prefix dispatch, `eftb envs`, and rollouts of
//! PettingZoo and highway-env environments through the same code as the Rust backends. With the
//! `python` feature off, the same ids are a clear error.

use eftb::registry;
use eftb_api::Params;

#[cfg(not(feature = "python"))]
#[test]
fn python_ids_need_the_feature() {
    let err = match registry::make("pz/mpe2.simple_spread_v3", &Params::new()) {
        Ok(_) => panic!("built a Python env without the python feature"),
        Err(e) => e.to_string(),
    };
    assert!(err.contains("--features python"), "{err}");
    assert!(registry::scenarios()
        .iter()
        .all(|s| !s.id.starts_with("pz/")));
}

#[cfg(feature = "python")]
mod with_python {
    use super::*;
    use eftb::rollout::{rollout, FixedPolicy, RolloutConfig};
    use std::process::Command;

    #[test]
    fn registry_lists_and_dispatches_python_ids() {
        let ids: Vec<String> = registry::scenarios().into_iter().map(|s| s.id).collect();
        for id in ["pz/mpe2.simple_spread_v3", "highway/highway-fast-v0"] {
            assert!(ids.iter().any(|i| i == id), "{id} not listed: {ids:?}");
        }
        // Not listed, still built (open-ended ids).
        let env = registry::make("pz/mpe2.simple_push_v3", &Params::new()).unwrap();
        assert_eq!(env.spec().id, "pz/mpe2.simple_push_v3");
        assert_eq!(env.n_agents(), 2);
    }

    #[test]
    fn sumo_envs_are_listed_and_roll_out_alike_on_any_thread_count() {
        let ids: Vec<String> = registry::scenarios().into_iter().map(|s| s.id).collect();
        for id in ["sumo/ring", "sumo/ring-humans", "sumo/ring-single"] {
            assert!(ids.iter().any(|i| i == id), "{id} not listed: {ids:?}");
        }
        // Evaluation episodes in parallel: one SUMO process per environment.
        let cfg = RolloutConfig {
            policy: FixedPolicy::Random,
            episodes: 4,
            seed: 3,
            character: None,
        };
        let mut p = Params::new();
        p.insert("horizon".into(), "25".into());
        let run = |threads: usize| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap()
                .install(|| rollout("sumo/ring", &p, &cfg, &|| {}).unwrap())
        };
        let one = run(1);
        assert_eq!(one, run(3));
        assert_eq!(one[0].steps, 25);
        assert_ne!(one[0].returns, one[1].returns);
    }

    #[test]
    fn python_rollouts_are_reproducible_on_any_thread_count() {
        let cfg = RolloutConfig {
            policy: FixedPolicy::Random,
            episodes: 6,
            seed: 9,
            character: None,
        };
        let mut p = Params::new();
        p.insert("continuous_actions".into(), "true".into());
        let run = |threads: usize| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap()
                .install(|| rollout("pz/mpe2.simple_spread_v3", &p, &cfg, &|| {}).unwrap())
        };
        let one = run(1);
        assert_eq!(one, run(3));
        assert_eq!(one[0].steps, 25);
        assert_ne!(one[0].returns, one[1].returns);
    }

    #[test]
    fn cli_rollouts_of_python_envs() {
        let out_csv = std::env::temp_dir().join(format!("eftb-py-{}.csv", std::process::id()));
        let out = Command::new(env!("CARGO_BIN_EXE_eftb"))
            .args([
                "rollout",
                "--env",
                "pz/mpe2.simple_spread_v3",
                "--policy",
                "random",
            ])
            .args(["--episodes", "100", "--out"])
            .arg(&out_csv)
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let csv = std::fs::read_to_string(&out_csv).unwrap();
        assert_eq!(csv.lines().count(), 1 + 100 * 3);
        assert!(csv.starts_with("episode,agent,return,agent_name,seed,steps"));
        std::fs::remove_file(&out_csv).unwrap();

        // Same command in a fresh process (a fresh interpreter): the same numbers.
        let highway = |out: &std::path::Path| {
            let o = Command::new(env!("CARGO_BIN_EXE_eftb"))
                .args([
                    "rollout",
                    "--env",
                    "highway/highway-fast-v0",
                    "--policy",
                    "random",
                ])
                .args(["--param", "controlled_vehicles=2", "--param", "duration=6"])
                .args(["--episodes", "3", "--seed", "4", "--out"])
                .arg(out)
                .output()
                .unwrap();
            assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
            let text = std::fs::read_to_string(out).unwrap();
            std::fs::remove_file(out).unwrap();
            text
        };
        assert_eq!(highway(&out_csv), highway(&out_csv));

        let out = Command::new(env!("CARGO_BIN_EXE_eftb"))
            .args(["rollout", "--env", "highway/highway-fast-v0"])
            .args(["--param", "controlled_vehicles=4", "--param", "duration=8"])
            .args(["--policy", "random", "--episodes", "2"])
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let text = String::from_utf8_lossy(&out.stdout);
        assert!(text.contains("vehicle_3"), "{text}");

        let out = Command::new(env!("CARGO_BIN_EXE_eftb"))
            .args(["envs", "highway"])
            .output()
            .unwrap();
        let text = String::from_utf8_lossy(&out.stdout);
        assert!(
            text.contains("collision, right_lane, high_speed, on_road"),
            "{text}"
        );

        // A bad config key: a clear error naming it, exit status 2.
        let out = Command::new(env!("CARGO_BIN_EXE_eftb"))
            .args([
                "rollout",
                "--env",
                "highway/highway-fast-v0",
                "--param",
                "lanes=3",
            ])
            .output()
            .unwrap();
        assert_eq!(out.status.code(), Some(2));
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            err.contains("unknown parameter 'lanes'") && err.contains("lanes_count"),
            "{err}"
        );
    }
    /// ToM2C's target mapping on mpe2's own simple_spread through the bridge: `eftb train`,
    /// then `eftb eval --method policy` of its checkpoint.
    #[test]
    fn tom2c_trains_and_evaluates_on_mpe2_simple_spread() {
        let dir = std::env::temp_dir().join(format!("eftb-py-tom2c-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let out = Command::new(env!("CARGO_BIN_EXE_eftb"))
            .args([
                "train",
                "--env",
                "pz/mpe2.simple_spread_v3",
                "--algo",
                "tom2c",
            ])
            .args([
                "--episodes",
                "8",
                "--seed",
                "1",
                "--config",
                "n_envs=4",
                "--out",
            ])
            .arg(&dir)
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let csv = std::fs::read_to_string(dir.join("train.csv")).unwrap();
        assert_eq!(csv.lines().count(), 1 + 8, "{csv}");
        let eval = dir.join("eval.csv");
        let out = Command::new(env!("CARGO_BIN_EXE_eftb"))
            .args(["eval", "--checkpoint"])
            .arg(dir.join("checkpoint.json"))
            .args(["--env", "pz/mpe2.simple_spread_v3", "--method", "policy"])
            .args(["--seeds", "2", "--out"])
            .arg(&eval)
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        assert_eq!(
            std::fs::read_to_string(&eval).unwrap().lines().count(),
            1 + 2 * 3
        );
        let _ = std::fs::remove_dir_all(&dir);
    }

    /// ToM2C's character variant on highway-env (no targets; two controlled vehicles, each
    /// sensing the other when in view): `eftb train`, then `eftb eval --method policy`.
    #[test]
    fn tom2c_character_variant_trains_and_evaluates_on_highway() {
        let dir = std::env::temp_dir().join(format!("eftb-py-tom2c-hw-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let env = [
            "--env",
            "highway/highway-fast-v0",
            "--param",
            "controlled_vehicles=2",
        ];
        let out = Command::new(env!("CARGO_BIN_EXE_eftb"))
            .args(["train", "--algo", "tom2c"])
            .args(env)
            .args(["--episodes", "4", "--seed", "1", "--config", "n_envs=2"])
            .args(["--config", "a2c_steps=10", "--out"])
            .arg(&dir)
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let csv = std::fs::read_to_string(dir.join("train.csv")).unwrap();
        assert_eq!(csv.lines().count(), 1 + 4, "{csv}");
        assert!(csv.lines().next().unwrap().contains("tom_char_l1"), "{csv}");
        let eval = dir.join("eval.csv");
        let out = Command::new(env!("CARGO_BIN_EXE_eftb"))
            .args(["eval", "--checkpoint"])
            .arg(dir.join("checkpoint.json"))
            .args(env)
            .args(["--method", "policy", "--seeds", "2", "--out"])
            .arg(&eval)
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        assert_eq!(
            std::fs::read_to_string(&eval).unwrap().lines().count(),
            1 + 2 * 2
        );
        let _ = std::fs::remove_dir_all(&dir);
    }

    /// `eftb replay` on a backend that cannot restore a state: refused before anything is
    /// written, saying what a CLI user can do instead (not only the API calls).
    #[test]
    fn replay_on_a_python_backend_says_what_to_do_instead() {
        let dir = std::env::temp_dir().join(format!("eftb-pyreplay-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let init = dir.join("init.json");
        std::fs::write(&init, "{}").unwrap();
        let acts = dir.join("a.csv");
        std::fs::write(&acts, "step,agent,discrete\n0,0,1\n0,1,1\n0,2,1\n").unwrap();
        let traj = dir.join("t.csv");
        let out = Command::new(env!("CARGO_BIN_EXE_eftb"))
            .args(["replay", "--env", "pz/mpe2.simple_spread_v3", "--init"])
            .arg(&init)
            .arg("--actions")
            .arg(&acts)
            .arg("--out")
            .arg(&traj)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{err}");
        assert!(err.contains("cannot restore a state"), "{err}");
        assert!(
            err.contains("`eftb replay --init` cannot start it")
                && err.contains("`eftb rollout --env pz/mpe2.simple_spread_v3 --seed N`"),
            "{err}"
        );
        assert!(!traj.exists());
        let _ = std::fs::remove_dir_all(dir);
    }
}
