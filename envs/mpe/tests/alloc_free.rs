//! `step`, `observe` and the reward accessors allocate nothing (counted by a global allocator
//! that tallies this thread's allocations).

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use eftb_api::conformance::{random_actions, CheckRng};
use eftb_api::Env;
use eftb_mpe::{Kind, MpeConfig, MpeEnv};

struct Counting;

thread_local! {
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
        System.alloc(layout)
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        System.dealloc(ptr, layout)
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
        System.realloc(ptr, layout, new_size)
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn allocations() -> usize {
    ALLOCATIONS.with(Cell::get)
}

#[test]
fn stepping_and_observing_allocate_nothing() {
    for kind in [Kind::Spread, Kind::Adversary, Kind::Tag] {
        for cont in [false, true] {
            let mut env = MpeEnv::new(MpeConfig::default_for(kind).continuous(cont));
            env.reset(3).unwrap();
            let mut rng = CheckRng::new(3);
            let table: Vec<_> = (0..64).map(|_| random_actions(&env, &mut rng)).collect();
            let dims: Vec<usize> = env
                .spec()
                .agents
                .iter()
                .map(|a| a.observation.dim())
                .collect();
            let mut obs = vec![0.0f32; 64];
            let mut sum = 0.0f32;

            let before = allocations();
            for joint in table.iter().take(env.spec().max_steps) {
                env.step(joint).unwrap();
                for (i, &d) in dims.iter().enumerate() {
                    env.observe(i, &mut obs[..d]);
                    sum += env.default_reward(i) + obs[0];
                }
            }
            env.reset(4).unwrap();
            let after = allocations();
            assert!(sum.is_finite());
            assert_eq!(after - before, 0, "{kind:?} continuous={cont}: allocations");
        }
    }
    // The counter works: an allocation is seen.
    let before = allocations();
    let v = std::hint::black_box(vec![1u8; 100]);
    assert!(allocations() > before && v.len() == 100);
}
