//! Learning curve of multi-character TD3 on `toy/line`, with and without relabelling.
//! `cargo run --release -p eftb-baselines --example td3_toy -- EPISODES RELABEL SEED`
use eftb_api::toy::LineWorld;
use eftb_baselines::td3::{evaluate_policy, Td3, Td3Config};
use eftb_baselines::CharacterSpace;
use rand::SeedableRng;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let episodes: usize = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(200);
    let relabel: f32 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(0.0);
    let seed: u64 = args.get(3).and_then(|s| s.parse().ok()).unwrap_or(0);
    let mut env = LineWorld::new(2, 25);
    let space = CharacterSpace::new_box(vec![0.2, 0.0], vec![1.0, 2.0]).unwrap();
    let cfg = Td3Config {
        learning_starts: 256,
        relabel,
        ..Td3Config::default()
    };
    let mut td3 = Td3::new(eftb_api::Env::spec(&env), space.clone(), cfg, seed).unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(999);
    let eval_chars: Vec<Vec<Vec<f32>>> = (0..20)
        .map(|_| (0..2).map(|_| space.sample_vec(&mut rng)).collect())
        .collect();
    let eval = |td3: &Td3, env: &mut LineWorld| {
        let mut s = 0.0;
        for (k, ch) in eval_chars.iter().enumerate() {
            let r = evaluate_policy(&td3.policy, env, ch, 10_000 + k as u64, 25).unwrap();
            s += r.iter().sum::<f32>() / 2.0;
        }
        s / eval_chars.len() as f32
    };
    println!("episode,env_steps,eval_return,train_return,critic_loss,actor_loss");
    println!("0,0,{},,,", eval(&td3, &mut env));
    for ep in 0..episodes {
        let st = td3.train_episode(&mut env, ep as u64, 25).unwrap();
        if (ep + 1) % 20 == 0 {
            println!(
                "{},{},{},{},{},{}",
                ep + 1,
                st.env_steps,
                eval(&td3, &mut env),
                st.mean_return,
                st.critic_loss.map_or(String::new(), |x| x.to_string()),
                st.actor_loss.map_or(String::new(), |x| x.to_string())
            );
        }
    }
}
