//! `eftb replay`: apply an action sequence from an explicit initial state; write the trajectory.

use std::path::PathBuf;

use anyhow::Result;
use eftb_api::parse_params;

use crate::registry;
use crate::replay::{read_actions, read_state, replay, write_trajectory};

/// `eftb replay`: an actions CSV applied from an initial state JSON.
#[derive(clap::Args)]
pub struct Args {
    /// Environment id (see `eftb envs`).
    #[arg(long)]
    pub env: String,
    /// Backend parameter KEY=VALUE (repeatable).
    #[arg(long = "param", value_name = "KEY=VALUE", allow_hyphen_values = true)]
    pub params: Vec<String>,
    /// Initial state JSON (the backend's `state()` layout).
    #[arg(long)]
    pub init: PathBuf,
    /// Actions CSV: step,agent,discrete,a0,a1,...
    #[arg(long)]
    pub actions: PathBuf,
    /// Output trajectory CSV.
    #[arg(long)]
    pub out: PathBuf,
}

/// Replay the actions and write every observation and reward.
pub fn run(args: Args) -> Result<()> {
    let params = parse_params(&args.params)?;
    let mut env = registry::make(&args.env, &params)?;
    let init = read_state(&args.init)?;
    let actions = read_actions(&args.actions, env.spec())?;
    let rows = replay(env.as_mut(), &init, &actions)?;
    write_trajectory(&args.out, env.spec(), &rows)?;
    println!(
        "replayed {} steps of {} agents; wrote {}",
        actions.len(),
        env.n_agents(),
        args.out.display()
    );
    Ok(())
}
