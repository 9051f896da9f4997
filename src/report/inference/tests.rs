//! The inference section's numbers: the chance baselines (always the centre, a uniform guess) on
//! the suites' character boxes, and the reach table's convergence criterion.

use super::*;
use crate::report::load::{box_of, boxes_of};

/// The 10 held-out characters of `suites/driving.toml` in the authors' box: always
/// answering the centre scores 70.6 %, a uniform guess 62.0 % (issue 23).
#[test]
fn chance_baselines_of_a_union_average_its_boxes() {
    let json = r#"{"kind":"union","boxes":[{"low":[1.5,0.0,0.1],"high":[2.1,0.0,0.5]},{"low":[0.0,1.5,0.1],"high":[0.0,2.1,0.5]}]}"#;
    let boxes = boxes_of(json);
    assert_eq!(boxes.len(), 2);
    assert_eq!(boxes[1], (vec![0.0, 1.5, 0.1], vec![0.0, 2.1, 0.5]));
    assert!(boxes_of(r#"{"kind":"finite","points":[[0.1]]}"#).is_empty());
    let truth = vec![0.0, 1.8, 0.3];
    let t = |boxes: Vec<(Vec<f64>, Vec<f64>)>| Trace {
        experiment: "e".into(),
        steps: 10,
        noise: 0.0,
        seed: 0,
        character: 0,
        truth: truth.clone(),
        last: truth.clone(),
        l1: vec![],
        boxes,
    };
    let union = t(boxes.clone());
    let (a, b) = (t(vec![boxes[0].clone()]), t(vec![boxes[1].clone()]));
    for f in [
        Trace::centre_accuracy as fn(&Trace) -> Option<f64>,
        Trace::uniform_accuracy,
        Trace::centre_l1,
        Trace::uniform_l1,
    ] {
        let (u, x, y) = (f(&union).unwrap(), f(&a).unwrap(), f(&b).unwrap());
        assert!((u - (x + y) / 2.0).abs() < 1e-12, "{u} {x} {y}");
    }
    // The right box's centre is the truth here: accuracy 100, L1 0; the other box's centre
    // [1.8, 0, 0.3] misses c_1 by 1.8 (absolute, the truth is 0) and c_2 by 1.8 / 1.8.
    assert_eq!(b.centre_accuracy(), Some(100.0));
    assert!((a.centre_accuracy().unwrap() - 100.0 * (1.0 - (1.8 + 1.0) / 3.0)).abs() < 1e-9);
    assert!((union.centre_l1().unwrap() - 1.8).abs() < 1e-12);
}

#[test]
fn chance_baselines_of_the_driving_characters() {
    let chars = [
        [1.560, 0.301, 0.305],
        [1.930, 0.141, 0.189],
        [1.801, 0.323, 0.413],
        [1.774, 0.392, 0.407],
        [1.876, 0.335, 0.196],
        [1.807, 0.144, 0.427],
        [1.725, 0.426, 0.374],
        [1.840, 0.184, 0.201],
        [1.990, 0.472, 0.422],
        [2.000, 0.305, 0.131],
    ];
    let space = box_of(r#"{"high":[2.0,0.5,0.5],"kind":"box","low":[1.5,0.1,0.1]}"#);
    assert_eq!(
        space,
        Some((vec![1.5, 0.1, 0.1], vec![2.0, 0.5, 0.5])),
        "read as written, in f64"
    );
    let traces: Vec<Trace> = chars
        .iter()
        .map(|c| Trace {
            experiment: "e".into(),
            steps: 1000,
            noise: 0.0,
            seed: 0,
            character: 0,
            truth: c.to_vec(),
            last: c.to_vec(),
            l1: vec![],
            boxes: space.clone().into_iter().collect(),
        })
        .collect();
    let centre = mean_where_all(&traces, |t| t.centre_accuracy()).unwrap();
    let uniform = mean_where_all(&traces, |t| t.uniform_accuracy()).unwrap();
    assert!((centre - 70.55287163912017).abs() < 1e-9, "{centre}");
    assert!((uniform - 62.00874132073662).abs() < 1e-9, "{uniform}");
    // The exact expectation against a Monte Carlo of uniform guesses.
    let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(1);
    let (lo, hi) = space.clone().unwrap();
    let draws = 200_000;
    let mut sum = 0.0;
    for i in 0..draws {
        let t = &traces[i % traces.len()];
        let g: Vec<f64> = lo
            .iter()
            .zip(&hi)
            .map(|(a, b)| rand::Rng::gen_range(&mut rng, *a..*b))
            .collect();
        sum += accuracy_of(&t.truth, &g);
    }
    let mc = sum / draws as f64;
    assert!(
        (mc - uniform).abs() < 0.1,
        "Monte Carlo {mc} vs exact {uniform}"
    );
    // In L1: the centre's and a uniform guess's, outside the box too.
    let t = &traces[0];
    assert!((t.centre_l1().unwrap() - (0.19 + 0.001 + 0.005)).abs() < 1e-12);
    assert_eq!(expected_abs_uniform(0.0, 1.0, 2.0), 1.5);
    assert_eq!(expected_abs_uniform(0.0, 1.0, 0.5), 0.25);
    assert!(box_of(r#"{"kind":"union","boxes":[]}"#).is_none());
}

#[test]
fn convergence_is_the_papers_criterion_by_default() {
    let mut d = Data::default();
    let trace = |l1: Vec<(u64, f64)>| Trace {
        experiment: "e".into(),
        steps: 10,
        noise: 0.0,
        seed: 0,
        character: 0,
        truth: vec![0.5],
        last: vec![0.5],
        l1,
        boxes: Vec::new(),
    };
    d.traces = vec![
        trace(vec![(0, 0.3), (1, 0.04), (2, 4e-4)]),
        trace(vec![(0, 0.3), (1, 0.05), (2, 6e-4)]),
    ];
    let r = &reach(&d, "e")[0];
    assert_eq!(r.threshold, 5e-4);
    assert_eq!(
        (r.reached, r.ours_reached),
        (1, 2),
        "L1 <= 5e-4; ours L1 < 0.05"
    );
    assert_eq!(r.first.unwrap().mean, 2.0);
    assert_eq!(
        r.ours_first.unwrap().mean,
        1.5,
        "0.05 itself does not count for ours (<, as before); 6e-4 does"
    );
    d.converge_l1.insert("e".into(), 0.1);
    assert_eq!(reach(&d, "e")[0].reached, 2);
    // A run that passed below and rose again is counted as passed, not as ended below.
    d.converge_l1.clear();
    d.traces
        .push(trace(vec![(0, 0.3), (12, 0.041), (20, 1e-4), (500, 0.203)]));
    let r = &reach(&d, "e")[0];
    assert_eq!((r.runs, r.reached, r.ended_below), (3, 2, 1));
    assert_eq!((r.ours_reached, r.ours_ended_below), (3, 2));
    let share = r.ended_share.unwrap();
    assert!(share.low > 0.0 && share.high < 1.0 && share.point() == 1.0 / 3.0);
    // The first iteration's interval never goes below 1.
    assert!(r.ours_first.unwrap().low() >= 1.0);
}
