//! Seeded fuzzing of every place outside input enters the library: scenario parameters, backend
//! states (`set_state` JSON), joint actions (live and finished episodes), `eftb replay`'s actions
//! CSV, checkpoints, and character spaces. Inputs are random and mutated valid ones from a fixed
//! seed (a fixed number of cases, so CI is reproducible). Each must give `Ok` or an error, never
//! a panic; a failed step or `set_state` must leave the state unchanged; a checkpoint either
//! loads whole (its policy too) or is refused.
//!
//! Run with `--nocapture` to see the number of cases per entry point.

use std::panic::{catch_unwind, AssertUnwindSafe};

use eftb::checkpoint::Checkpoint;
use eftb_api::{Action, Params};
use eftb_baselines::CharacterSpace;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde_json::Value;

const CASES: usize = 300;

/// Strings a user might type, or that break parsers.
fn nasty(rng: &mut ChaCha8Rng) -> String {
    let pool = [
        "",
        "0",
        "-1",
        "1",
        "2",
        "3",
        "1e309",
        "-1e309",
        "nan",
        "NaN",
        "inf",
        "-inf",
        "1.5",
        "0.0001",
        "99999999999999999999",
        "-0",
        "true",
        "false",
        "x",
        "🚗",
        "1,2",
        " 7 ",
        "1e-45",
        "4294967296",
        "18446744073709551616",
        "null",
        "[]",
        "{}",
    ];
    if rng.gen_bool(0.8) {
        pool[rng.gen_range(0..pool.len())].to_string()
    } else {
        format!("{}", rng.gen::<f64>() * 10f64.powi(rng.gen_range(-3..12)))
    }
}

/// A random JSON value.
fn random_value(rng: &mut ChaCha8Rng, depth: usize) -> Value {
    match rng.gen_range(0..if depth > 2 { 5 } else { 7 }) {
        0 => Value::Null,
        1 => Value::Bool(rng.gen()),
        2 => serde_json::json!(rng.gen_range(-1e12..1e12)),
        3 => serde_json::json!(rng.gen_range(-5i64..50)),
        4 => Value::String(nasty(rng)),
        5 => Value::Array(
            (0..rng.gen_range(0..4))
                .map(|_| random_value(rng, depth + 1))
                .collect(),
        ),
        _ => Value::Object(
            (0..rng.gen_range(0..3))
                .map(|i| (format!("k{i}"), random_value(rng, depth + 1)))
                .collect(),
        ),
    }
}

/// Mutate one node of `v` (replace, delete, resize an array, negate a number).
fn mutate(v: &mut Value, rng: &mut ChaCha8Rng) {
    match v {
        Value::Object(m) if !m.is_empty() && rng.gen_bool(0.8) => {
            let keys: Vec<String> = m.keys().cloned().collect();
            let k = &keys[rng.gen_range(0..keys.len())];
            match rng.gen_range(0..4) {
                0 => {
                    m.remove(k);
                }
                1 => {
                    m.insert(k.clone(), random_value(rng, 0));
                }
                _ => mutate(m.get_mut(k).unwrap(), rng),
            }
        }
        Value::Array(a) if !a.is_empty() && rng.gen_bool(0.8) => match rng.gen_range(0..4) {
            0 => {
                a.pop();
            }
            1 => a.push(a[0].clone()),
            _ => {
                let i = rng.gen_range(0..a.len());
                mutate(&mut a[i], rng)
            }
        },
        Value::Number(n) => {
            let x = n.as_f64().unwrap_or(0.0);
            *v = match rng.gen_range(0..4) {
                0 => serde_json::json!(-x),
                1 => serde_json::json!(x * 1e30),
                2 => serde_json::json!(x + 0.5),
                _ => random_value(rng, 0),
            };
        }
        other => *other = random_value(rng, 0),
    }
}

fn no_panic<T>(what: &str, input: &str, f: impl FnOnce() -> T) -> T {
    match catch_unwind(AssertUnwindSafe(f)) {
        Ok(t) => t,
        Err(_) => panic!("{what} panicked on input: {input}"),
    }
}

fn rust_ids() -> Vec<String> {
    eftb::registry::scenarios()
        .into_iter()
        .map(|s| s.id)
        // The Rust backends: every id the Python bridge does not own (pz/, highway/, sumo/,
        // smax/), whatever prefixes it gains.
        .filter(|id| !eftb_python::is_python_id(id))
        .collect()
}

#[test]
fn fuzz_scenario_parameters() {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let (mut n, mut accepted, mut refused) = (0, 0, 0);
    for sc in eftb::registry::scenarios() {
        if eftb_python::is_python_id(&sc.id) {
            continue;
        }
        let keys: Vec<String> = sc.params.iter().map(|p| p.name.clone()).collect();
        for _ in 0..CASES / 4 {
            let mut raw = Vec::new();
            for _ in 0..rng.gen_range(1..4) {
                let k = if rng.gen_bool(0.9) {
                    keys[rng.gen_range(0..keys.len())].clone()
                } else {
                    nasty(&mut rng)
                };
                raw.push(format!("{k}={}", nasty(&mut rng)));
            }
            let shown = raw.join(" ");
            let built = no_panic("parse_params", &shown, || eftb_api::parse_params(&raw));
            if let Ok(p) = built {
                // Bounded sizes only: refuse absurd agent counts rather than allocate.
                let r = no_panic(&format!("{} build", sc.id), &shown, || sc.build(&p));
                match r {
                    Err(e) => {
                        assert!(!e.to_string().is_empty());
                        refused += 1;
                    }
                    Ok(_) => accepted += 1,
                }
            } else {
                refused += 1;
            }
            n += 1;
        }
    }
    // The fuzzer reaches both sides: some inputs build, some are refused.
    assert!(
        accepted > 0 && refused > 0,
        "{accepted} accepted, {refused} refused of {n}"
    );
    eprintln!("fuzz: --param: {n} cases ({accepted} built, {refused} refused), 0 panics");
}

#[test]
fn fuzz_set_state_and_steps() {
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let (mut n_state, mut n_step, mut n_accepted) = (0, 0, 0);
    for id in rust_ids() {
        let mut env = eftb::registry::make(&id, &Params::new()).unwrap();
        env.reset(3).unwrap();
        let valid = env.state();
        for _ in 0..CASES / 6 {
            // set_state with a mutated valid state: Ok, or an error that changes nothing.
            env.reset(rng.gen()).unwrap();
            let before = env.state();
            let mut v = valid.clone();
            for _ in 0..rng.gen_range(1..4) {
                mutate(&mut v, &mut rng);
            }
            let shown = v.to_string();
            let r = no_panic(&format!("{id} set_state"), &shown, || env.set_state(&v));
            if r.is_err() {
                assert_eq!(
                    env.state(),
                    before,
                    "{id}: a refused set_state changed the state"
                );
            } else {
                // An accepted state round-trips and is usable.
                n_accepted += 1;
                let s1 = env.state();
                env.set_state(&s1)
                    .unwrap_or_else(|e| panic!("{id}: its own state refused: {e}"));
                assert_eq!(
                    env.state(),
                    s1,
                    "{id}: an accepted state does not round-trip"
                );
                let acts: Vec<Action> = (0..env.n_agents()).map(|i| env.null_action(i)).collect();
                let _ = no_panic(&format!("{id} step after set_state"), &shown, || {
                    env.step(&acts)
                });
            }
            n_state += 1;
        }
        for case in 0..CASES / 6 {
            // Joint actions: wrong counts, lengths, NaN/inf, out-of-range discrete values.
            env.reset(case as u64).unwrap();
            if case % 5 == 0 {
                while !env.is_finished() {
                    let a: Vec<Action> = (0..env.n_agents()).map(|i| env.null_action(i)).collect();
                    env.step(&a).unwrap();
                }
            }
            let before = env.state();
            let count = if rng.gen_bool(0.2) {
                rng.gen_range(0..env.n_agents() + 2)
            } else {
                env.n_agents()
            };
            let acts: Vec<Action> = (0..count)
                .map(|i| {
                    let mut a = env.null_action(i.min(env.n_agents() - 1));
                    let len = if rng.gen_bool(0.2) {
                        rng.gen_range(0..4)
                    } else {
                        a.continuous.len()
                    };
                    a.continuous = (0..len)
                        .map(|_| match rng.gen_range(0..6) {
                            0 => f32::NAN,
                            1 => f32::INFINITY,
                            2 => -1e30,
                            _ => rng.gen_range(-2.0..2.0),
                        })
                        .collect();
                    a.discrete = match rng.gen_range(0..4) {
                        0 => None,
                        1 => Some(rng.gen_range(-100..100)),
                        2 => Some(i32::MIN),
                        _ => a.discrete,
                    };
                    a
                })
                .collect();
            let shown = format!("{acts:?}");
            let r = no_panic(&format!("{id} step"), &shown, || env.step(&acts));
            if let Err(e) = r {
                assert_eq!(
                    env.state(),
                    before,
                    "{id}: refused step ({e}) changed the state"
                );
            }
            n_step += 1;
        }
    }
    // Some mutated states are accepted (and so were checked to round-trip and step).
    assert!(n_accepted > 0, "no mutated state was accepted of {n_state}");
    eprintln!(
        "fuzz: set_state JSON: {n_state} cases ({n_accepted} accepted); joint actions: {n_step} cases; 0 panics"
    );
}

#[test]
fn fuzz_replay_actions_csv() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let dir = std::env::temp_dir().join(format!("eftb-fuzz-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("a.csv");
    let env = eftb::registry::make("mpe/simple_spread", &Params::new()).unwrap();
    let valid = "step,agent,discrete\n0,0,1\n0,1,2\n0,agent_2,0\n1,0,4\n1,1,3\n1,2,0\n";
    let (mut n, mut read) = (0, 0);
    for _ in 0..CASES {
        let mut text: Vec<String> = valid.lines().map(String::from).collect();
        for _ in 0..rng.gen_range(1..4) {
            let r = rng.gen_range(0..text.len());
            match rng.gen_range(0..5) {
                0 => {
                    text.remove(r);
                    if text.is_empty() {
                        text.push(String::new());
                    }
                }
                1 => text.insert(r, text[r].clone()),
                2 => {
                    let mut cells: Vec<String> = text[r].split(',').map(String::from).collect();
                    let c = rng.gen_range(0..cells.len());
                    cells[c] = nasty(&mut rng);
                    text[r] = cells.join(",");
                }
                3 => text[r].push_str(&format!(",{}", nasty(&mut rng))),
                _ => text[0].push_str(",a0"),
            }
        }
        let body = text.join("\n");
        std::fs::write(&path, &body).unwrap();
        let r = no_panic("read_actions", &body, || {
            eftb::replay::read_actions(&path, env.spec())
        });
        read += usize::from(r.is_ok());
        n += 1;
    }
    let _ = std::fs::remove_dir_all(dir);
    // Both sides are reached: some files are read, some refused.
    assert!(read > 0 && read < n, "{read} of {n} action files read");
    eprintln!("fuzz: replay actions CSV: {n} cases ({read} read), 0 panics");
}

#[test]
fn fuzz_checkpoints_and_character_spaces() {
    use eftb_baselines::{Td3, Td3Config};
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let env = eftb::registry::make("mpe/simple_tag", &Params::new()).unwrap();
    let space = CharacterSpace::new_box(vec![0.0; 2], vec![1.0; 2]).unwrap();
    let cfg = Td3Config {
        hidden: vec![8],
        ..Td3Config::default()
    };
    let td3 = Td3::new(env.spec(), space.clone(), cfg.clone(), 0).unwrap();
    let ck = Checkpoint::of_learner(
        &td3,
        env.spec(),
        eftb_baselines::config::to_value(&cfg),
        0,
        td3.characters.clone(),
        Some(space),
        None,
    );
    let text = ck.to_json();
    let valid: Value = serde_json::from_str(&text).unwrap();
    let (mut n_ck, mut n_space) = (0, 0);
    for case in 0..CASES {
        let input = match case % 3 {
            0 => text[..rng.gen_range(0..text.len())].to_string(),
            1 => {
                let mut b = text.clone().into_bytes();
                let i = rng.gen_range(0..b.len());
                b[i] ^= 1 << rng.gen_range(0..7);
                String::from_utf8_lossy(&b).into_owned()
            }
            _ => {
                let mut v = valid.clone();
                for _ in 0..rng.gen_range(1..3) {
                    mutate(&mut v, &mut rng);
                }
                v.to_string()
            }
        };
        let r = no_panic("Checkpoint::from_json", &input, || {
            Checkpoint::from_json(&input, "fuzz.json")
        });
        if let Ok(ck) = r {
            // Never half-loaded: an accepted checkpoint gives a policy that acts.
            let p = no_panic("load_policy", &input, || ck.load_policy()).unwrap();
            let _ = no_panic("act", &input, || {
                p.act(
                    0,
                    &vec![0.0; p.obs_dim(0)],
                    &[0.5, 0.5],
                    None,
                    &mut Default::default(),
                )
            });
        }
        n_ck += 1;
    }
    let spaces = [
        r#"{"kind":"box","low":[0,0],"high":[1,1]}"#,
        r#"{"kind":"union","boxes":[{"low":[0,0],"high":[0.4,1]},{"low":[0.6,0],"high":[1,1]}]}"#,
        r#"{"kind":"finite","points":[[0,1],[1,0]]}"#,
    ];
    for s in spaces {
        let valid: Value = serde_json::from_str(s).unwrap();
        for _ in 0..CASES / 3 {
            let mut v = valid.clone();
            mutate(&mut v, &mut rng);
            let t = v.to_string();
            if let Ok(sp) = no_panic("CharacterSpace::from_json", &t, || {
                CharacterSpace::from_json(&t, 2)
            }) {
                let c = no_panic("sample", &t, || sp.sample_vec(&mut rng));
                assert!(sp.contains(&c), "{t}: a sample outside the space");
            }
            n_space += 1;
        }
    }
    eprintln!("fuzz: checkpoints: {n_ck} cases; character spaces: {n_space} cases; 0 panics");
}

/// Counts on the command line (issue 17, limits): a value in `1..=cap` parses, anything else
/// (0, past the cap, negative, not an integer, u64::MAX) is refused by clap naming the flag,
/// before anything runs.
#[test]
fn fuzz_count_flags() {
    use clap::Parser;
    use eftb::cli::{limits, Cli};
    let base = |cmd: &str| -> Vec<&'static str> {
        match cmd {
            "rollout" => vec!["eftb", "rollout", "--env", "toy/line"],
            "train" => vec![
                "eftb", "train", "--env", "toy/line", "--algo", "eft", "--seed", "0", "--out", "o",
            ],
            "eval" => vec![
                "eftb",
                "eval",
                "--checkpoint",
                "c",
                "--env",
                "toy/line",
                "--method",
                "proposed",
                "--out",
                "o",
            ],
            _ => vec![
                "eftb",
                "infer",
                "--checkpoint",
                "c",
                "--env",
                "toy/line",
                "--character",
                "1,1",
                "--seed",
                "0",
                "--out",
                "o",
            ],
        }
    };
    let flags: [(&str, &str, u64); 14] = [
        ("rollout", "--episodes", limits::EPISODES),
        ("train", "--episodes", limits::EPISODES),
        ("train", "--frames", limits::FRAMES),
        ("train", "--steps", limits::STEPS),
        ("train", "--groups", limits::GROUPS),
        ("eval", "--seeds", limits::SEEDS),
        ("eval", "--steps", limits::STEPS),
        ("eval", "--groups", limits::GROUPS),
        ("eval", "--observe-steps", limits::STEPS),
        ("eval", "--iterations", limits::ITERATIONS),
        ("eval", "--restarts", limits::RESTARTS),
        ("infer", "--steps", limits::STEPS),
        ("infer", "--iterations", limits::ITERATIONS),
        ("infer", "--restarts", limits::RESTARTS),
    ];
    let mut rng = ChaCha8Rng::seed_from_u64(6);
    let (mut n, mut accepted) = (0, 0);
    for _ in 0..CASES {
        let (cmd, flag, cap) = flags[rng.gen_range(0..flags.len())];
        let value = match rng.gen_range(0..9) {
            0 => "0".to_string(),
            1 => cap.to_string(),
            2 => (cap + 1).to_string(),
            3 => u64::MAX.to_string(),
            4 => rng.gen::<u64>().to_string(),
            5 => rng.gen_range(1..=cap).to_string(),
            6 => format!("-{}", rng.gen_range(1..100)),
            7 => "1e3".to_string(),
            _ => nasty(&mut rng),
        };
        let mut args = base(cmd);
        // eval needs --seeds and infer --steps/--iterations unless they are the flag tried.
        for (c, f) in [
            ("eval", "--seeds"),
            ("infer", "--steps"),
            ("infer", "--iterations"),
        ] {
            if cmd == c && flag != f {
                args.extend([f, "1"]);
            }
        }
        let shown = format!("{} {flag} {value}", args.join(" "));
        let mut all: Vec<String> = args.iter().map(|s| s.to_string()).collect();
        all.push(format!("{flag}={value}"));
        let parsed = no_panic("clap", &shown, || Cli::try_parse_from(&all));
        let fits = value.parse::<u64>().is_ok_and(|v| (1..=cap).contains(&v));
        match parsed {
            Ok(_) => {
                assert!(fits, "accepted {shown}");
                accepted += 1;
            }
            Err(e) => {
                assert!(!fits, "refused {shown}: {e}");
                assert!(e.to_string().contains(flag), "{shown}: {e}");
            }
        }
        n += 1;
    }
    assert!(accepted > 0 && accepted < n);
    eprintln!("fuzz: count flags: {n} cases ({accepted} in range), 0 panics");
}
