//! The recorded-episode formats read back what they write, and bad files are named errors.

use eftb_api::conformance::{random_actions, CheckRng};
use eftb_api::Env;
use eftb_mpe::fixtures::{self, FixtureError};
use eftb_mpe::{Kind, MpeConfig, MpeEnv};

#[test]
fn actions_and_trajectories_round_trip() {
    for kind in [Kind::Spread, Kind::Adversary, Kind::Tag] {
        for cont in [false, true] {
            let mut env = MpeEnv::new(MpeConfig::default_for(kind).continuous(cont));
            env.reset(11).unwrap();
            let spec = env.spec().clone();
            let mut rng = CheckRng::new(11);
            let actions: Vec<_> = (0..25).map(|_| random_actions(&env, &mut rng)).collect();
            let text = fixtures::write_actions_csv(&spec, &actions);
            assert_eq!(
                fixtures::parse_actions_csv("a.csv", &text, &spec).unwrap(),
                actions
            );

            let start = env.state();
            let records = fixtures::replay(&mut env, &actions).unwrap();
            assert_eq!(records.len(), 26);
            assert!(records[0].rewards.iter().all(|&r| r == 0.0));
            let text = fixtures::write_trajectory_csv(&spec, &records);
            let back = fixtures::parse_trajectory_csv("t.csv", &text, &spec).unwrap();
            assert_eq!(back, records, "{kind:?} {cont}: exact f32 round trip");

            // Replaying from the same start gives the same records.
            env.set_state(&start).unwrap();
            assert_eq!(fixtures::replay(&mut env, &actions).unwrap(), records);
        }
    }
}

fn csv_error(e: FixtureError) -> (usize, String) {
    match e {
        FixtureError::Csv { line, reason, .. } => (line, reason),
        other => panic!("not a CSV error: {other}"),
    }
}

#[test]
fn bad_action_files_name_line_and_field() {
    let env = MpeEnv::new(MpeConfig::default_for(Kind::Spread));
    let spec = env.spec();
    let head = "step,agent,discrete,a0,a1,a2,a3,a4\n";
    let parse = |body: &str| fixtures::parse_actions_csv("x.csv", &format!("{head}{body}"), spec);

    let (line, why) = csv_error(parse("0,agent_9,1,,,,,\n").unwrap_err());
    assert_eq!(line, 2);
    assert!(
        why.contains("agent_9") && why.contains("agent_0, agent_1, agent_2"),
        "{why}"
    );

    let (_, why) = csv_error(parse("0,agent_0,7,,,,,\n").unwrap_err());
    assert!(why.contains("outside {0..4}"), "{why}");

    let (_, why) = csv_error(parse("0,agent_0,,,,,,\n").unwrap_err());
    assert!(why.contains("discrete is empty"), "{why}");

    let (_, why) = csv_error(parse("0,agent_0,1,0.5,,,,\n").unwrap_err());
    assert!(why.contains("a0 must be empty"), "{why}");

    let (line, why) = csv_error(parse("0,agent_0,1,,,,,\n0,agent_0,2,,,,,\n").unwrap_err());
    assert_eq!(line, 3);
    assert!(why.contains("second row"), "{why}");

    let (_, why) = csv_error(parse("0,agent_0,1,,,,,\n0,agent_1,1,,,,,\n").unwrap_err());
    assert!(why.contains("no row for step 0, agent agent_2"), "{why}");

    let (_, why) = csv_error(parse("0,agent_0,1,,,\n").unwrap_err());
    assert!(why.contains("cells"), "{why}");

    let err = fixtures::parse_actions_csv("x.csv", "step,agent,action\n", spec).unwrap_err();
    assert!(err.to_string().contains("header"), "{err}");

    // Agents may be given by index; continuous files need finite values in range.
    assert!(parse("0,0,1,,,,,\n0,1,0,,,,,\n0,2,4,,,,,\n").is_ok());
    let cont = MpeEnv::new(MpeConfig::default_for(Kind::Spread).continuous(true));
    let cspec = cont.spec();
    let p = |body: &str| fixtures::parse_actions_csv("c.csv", &format!("{head}{body}"), cspec);
    let (_, why) = csv_error(p("0,agent_0,,0,0,nan,0,0\n").unwrap_err());
    assert!(why.contains("a2 = 'nan'"), "{why}");
    let (_, why) = csv_error(p("0,agent_0,,0,0,1.5,0,0\n").unwrap_err());
    assert!(why.contains("outside [0, 1]"), "{why}");
}
