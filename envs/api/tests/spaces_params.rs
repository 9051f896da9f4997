use eftb_api::{
    parse_params, Action, ActionSpace, BoxSpace, DiscreteSpace, EnvError, ParamReader, ParamSpec,
};

#[test]
fn symmetric_discrete_is_paper_w() {
    let d = DiscreteSpace::symmetric(1);
    assert_eq!((d.n, d.min(), d.max()), (3, -1, 1));
    assert_eq!(d.half_width(), Some(1));
    assert_eq!(DiscreteSpace::new(5).half_width(), None);
    assert_eq!(d.index_of(-1), 0);
    assert_eq!(d.value_at(2), 1);
}

#[test]
fn action_checks_name_the_problem() {
    let s = ActionSpace::hybrid(BoxSpace::uniform(1, -3.0, 3.0), DiscreteSpace::symmetric(1));
    assert!(s.check(0, &Action::new(vec![2.0], Some(1))).is_ok());
    let e = s.check(4, &Action::new(vec![3.5], Some(0))).unwrap_err();
    assert_eq!(
        e,
        EnvError::OutOfRange {
            agent: 4,
            index: 0,
            value: 3.5,
            low: -3.0,
            high: 3.0
        }
    );
    assert!(e.to_string().contains("outside [-3, 3]"), "{e}");
    let e = s.check(0, &Action::new(vec![0.0], Some(2))).unwrap_err();
    assert!(e.to_string().contains("{-1..1}"), "{e}");
    assert!(matches!(
        s.check(0, &Action::continuous(vec![0.0])),
        Err(EnvError::MissingDiscrete { .. })
    ));
    let c = ActionSpace::continuous(BoxSpace::uniform(2, 0.0, 1.0));
    assert!(matches!(
        c.check(0, &Action::new(vec![0.0, 0.0], Some(0))),
        Err(EnvError::UnexpectedDiscrete { .. })
    ));
    assert!(matches!(
        c.check(0, &Action::continuous(vec![0.0])),
        Err(EnvError::ActionLength {
            expected: 2,
            got: 1,
            ..
        })
    ));
}

#[test]
fn params_refuse_unknown_and_out_of_range() {
    let specs = vec![
        ParamSpec::new("N", 3, "integer in 1..=10", "agents"),
        ParamSpec::new("local_ratio", 0.5, "real in [0, 1]", "mix"),
        ParamSpec::new("continuous_actions", false, "true or false", "mode"),
    ];
    let p = parse_params(&["N=4", "local_ratio=0.25"]).unwrap();
    let mut r = ParamReader::new(&p, &specs).unwrap();
    assert_eq!(r.usize("N", 1, 10).unwrap(), 4);
    assert_eq!(r.float("local_ratio", 0.0, 1.0).unwrap(), 0.25);
    assert!(!r.bool("continuous_actions").unwrap());

    let p = parse_params(&["M=4"]).unwrap();
    let e = ParamReader::new(&p, &specs).err().unwrap();
    assert!(
        e.to_string().contains("unknown parameter 'M'") && e.to_string().contains("N, local_ratio"),
        "{e}"
    );

    let p = parse_params(&["N=40"]).unwrap();
    let e = ParamReader::new(&p, &specs)
        .unwrap()
        .usize("N", 1, 10)
        .unwrap_err();
    assert!(e.to_string().contains("integer in 1..=10"), "{e}");
    let p = parse_params(&["N=x"]).unwrap();
    assert!(ParamReader::new(&p, &specs)
        .unwrap()
        .usize("N", 1, 10)
        .is_err());
    assert!(parse_params(&["novalue"]).is_err());
}
