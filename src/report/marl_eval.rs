//! marl-eval's raw-data JSON layout (Gorsane et al. 2022; PyPI `id-marl-eval`):
//! `env -> task -> algorithm -> run -> step_k {step_count, metric: [..]}` plus
//! `absolute_metrics {metric: [..]}` per run.
//!
//! Here: env is the backend (`mpe`, `driving`), task is `<experiment>_n<n>`, algorithm the
//! method, run `run_<training seed>`; one step, `step_0`, at the frames the policy was trained
//! for, with `return` listing the thinking agent's return per evaluation society (the same list
//! under `absolute_metrics`).

use serde_json::{json, Map, Value};

use super::scores::main_scores;
use super::Data;

/// The main scores of every experiment in marl-eval's JSON layout (`marl_eval.json`): backend -> `<exp>_n<n>` -> method -> `run_<seed>`.
pub fn to_json(data: &Data) -> Value {
    let exps: Vec<String> = super::ordered(data.runs.iter().map(|r| r.experiment.clone()));
    to_json_experiments(data, &exps)
}

/// [`to_json`] of the named experiments.
pub fn to_json_experiments(data: &Data, experiments: &[String]) -> Value {
    let mut root = Map::new();
    for e in experiments {
        for s in main_scores(data, e) {
            let env = s.env.split('/').next().unwrap_or(&s.env).to_string();
            let task = format!("{}_n{}", s.experiment, s.n);
            let metrics = json!({ "return": s.per_seed });
            let mut run = Map::new();
            run.insert(
                "step_0".into(),
                json!({ "step_count": s.frames, "return": s.per_seed }),
            );
            run.insert("absolute_metrics".into(), metrics);
            let algos = root
                .entry(env)
                .or_insert_with(|| Value::Object(Map::new()))
                .as_object_mut()
                .expect("object")
                .entry(task)
                .or_insert_with(|| Value::Object(Map::new()))
                .as_object_mut()
                .expect("object");
            algos
                .entry(s.method.clone())
                .or_insert_with(|| Value::Object(Map::new()))
                .as_object_mut()
                .expect("object")
                .insert(format!("run_{}", s.seed), Value::Object(run));
        }
    }
    Value::Object(root)
}
