//! A two-way fork-join whose partner thread spins between jobs instead of sleeping: what a
//! `VecEnv` step on two threads uses to give half of its copies to the second core.
//!
//! A step of 1024 `mpe/simple_spread` copies is about 200 us of work. Handing half of it to a
//! rayon pool means waking a parked worker through the kernel, which on this project's 2-core VMs
//! costs about what the second core gives back (two threads were slower than one at 64 copies
//! and gained little at 1024). [`join`] posts the second half into a slot that an already
//! spinning thread takes within about a microsecond. The partner spins for [`SPIN`] after its
//! last job, then parks: it costs a core only while steps keep coming.
//!
//! Whichever thread runs a half runs the same code on the same copies, so results do not depend
//! on whether the partner took it; when the partner is busy (another `VecEnv` stepping at the
//! same time, or a join inside a half) both halves run on the calling thread.

use std::cell::UnsafeCell;
use std::panic::{catch_unwind, resume_unwind, AssertUnwindSafe};
use std::sync::atomic::{AtomicBool, AtomicPtr, AtomicU8, AtomicUsize, Ordering};
use std::sync::OnceLock;
use std::thread::Thread;
use std::time::{Duration, Instant};

/// How long the partner spins after its last job before it parks.
pub const SPIN: Duration = Duration::from_millis(2);

const IDLE: u8 = 0;
const POSTING: u8 = 1;
const POSTED: u8 = 2;
const TAKEN: u8 = 3;
const DONE: u8 = 4;

/// The one slot a caller posts its second half into.
struct Partner {
    state: AtomicU8,
    /// The posted job: its data and the function that runs it.
    data: AtomicPtr<()>,
    exec: AtomicUsize,
    parked: AtomicBool,
    thread: Thread,
}

fn partner() -> &'static Partner {
    static PARTNER: OnceLock<&'static Partner> = OnceLock::new();
    PARTNER.get_or_init(|| {
        let (tx, rx) = std::sync::mpsc::channel::<&'static Partner>();
        let handle = std::thread::Builder::new()
            .name("eftb-pair".into())
            .spawn(move || serve(rx.recv().expect("the partner's slot")))
            .expect("spawning the pair partner thread");
        let p: &'static Partner = Box::leak(Box::new(Partner {
            state: AtomicU8::new(IDLE),
            data: AtomicPtr::new(std::ptr::null_mut()),
            exec: AtomicUsize::new(0),
            parked: AtomicBool::new(false),
            thread: handle.thread().clone(),
        }));
        tx.send(p).expect("the partner thread is running");
        p
    })
}

/// The partner's loop: take posted jobs; spin [`SPIN`] after the last one, then park.
fn serve(p: &'static Partner) -> ! {
    let mut last = Instant::now();
    let mut spins = 0u32;
    loop {
        if p.state.load(Ordering::Acquire) == POSTED
            && p.state
                .compare_exchange(POSTED, TAKEN, Ordering::Acquire, Ordering::Relaxed)
                .is_ok()
        {
            let data = p.data.load(Ordering::Relaxed);
            let exec = p.exec.load(Ordering::Relaxed);
            // SAFETY: `exec` was stored from an `unsafe fn(*const ())` by `join`, which keeps
            // `data` alive until it sees DONE.
            unsafe {
                let exec: unsafe fn(*const ()) = std::mem::transmute(exec);
                exec(data);
            }
            p.state.store(DONE, Ordering::Release);
            last = Instant::now();
            continue;
        }
        std::hint::spin_loop();
        spins = spins.wrapping_add(1);
        if spins % 1024 == 0 && last.elapsed() > SPIN {
            p.parked.store(true, Ordering::SeqCst);
            if p.state.load(Ordering::SeqCst) != POSTED {
                std::thread::park();
            }
            p.parked.store(false, Ordering::SeqCst);
            last = Instant::now();
        }
    }
}

/// The second half as the partner sees it: the closure, then its result.
struct Job<B, RB> {
    f: UnsafeCell<Option<B>>,
    result: UnsafeCell<Option<std::thread::Result<RB>>>,
}

/// Run the job at `data` (a `Job<B, RB>`), catching a panic into its result.
///
/// # Safety
/// `data` points to a live `Job<B, RB>` that no other thread touches until this returns.
unsafe fn run_job<B: FnOnce() -> RB, RB>(data: *const ()) {
    let job = &*(data as *const Job<B, RB>);
    let f = (*job.f.get()).take().expect("a job runs once");
    *job.result.get() = Some(catch_unwind(AssertUnwindSafe(f)));
}

/// Run `a` and `b`, `b` on the partner thread where it is free, and return both results.
/// Either half's panic is raised here once both have finished.
pub fn join<A, B, RA, RB>(a: A, b: B) -> (RA, RB)
where
    A: FnOnce() -> RA + Send,
    B: FnOnce() -> RB + Send,
    RA: Send,
    RB: Send,
{
    let p = partner();
    if p.state
        .compare_exchange(IDLE, POSTING, Ordering::Acquire, Ordering::Relaxed)
        .is_err()
    {
        return (a(), b());
    }
    let job = Job::<B, RB> {
        f: UnsafeCell::new(Some(b)),
        result: UnsafeCell::new(None),
    };
    let data = &job as *const Job<B, RB> as *mut ();
    p.data.store(data, Ordering::Relaxed);
    p.exec.store(
        run_job::<B, RB> as unsafe fn(*const ()) as usize,
        Ordering::Relaxed,
    );
    p.state.store(POSTED, Ordering::SeqCst);
    if p.parked.load(Ordering::SeqCst) {
        p.thread.unpark();
    }
    let ra = catch_unwind(AssertUnwindSafe(a));
    if p.state
        .compare_exchange(POSTED, POSTING, Ordering::Acquire, Ordering::Relaxed)
        .is_ok()
    {
        // Not taken: run it here.
        // SAFETY: the partner can no longer take the job; `job` is alive on this stack.
        unsafe { run_job::<B, RB>(data) };
    } else {
        while p.state.load(Ordering::Acquire) != DONE {
            std::hint::spin_loop();
        }
    }
    p.state.store(IDLE, Ordering::Release);
    let rb = job.result.into_inner().expect("the second half ran");
    match (ra, rb) {
        (Ok(ra), Ok(rb)) => (ra, rb),
        (Err(e), _) | (_, Err(e)) => resume_unwind(e),
    }
}

#[cfg(test)]
mod tests {
    use super::join;

    #[test]
    fn both_halves_run_and_return_in_order() {
        for i in 0..2000u64 {
            let mut left = vec![0u64; 64];
            let mut right = vec![0u64; 64];
            let (x, y) = join(
                || {
                    left.iter_mut().for_each(|v| *v = i);
                    i * 2
                },
                || {
                    right.iter_mut().for_each(|v| *v = i + 1);
                    i * 3
                },
            );
            assert_eq!((x, y), (i * 2, i * 3));
            assert!(left.iter().all(|&v| v == i) && right.iter().all(|&v| v == i + 1));
        }
    }

    #[test]
    fn nested_and_concurrent_joins_fall_back_to_the_caller() {
        let handles: Vec<_> = (0..4u64)
            .map(|t| {
                std::thread::spawn(move || {
                    (0..500u64)
                        .map(|i| {
                            let (a, (b, c)) = join(|| i + t, || join(|| i * 2, || i * 3));
                            a + b + c
                        })
                        .sum::<u64>()
                })
            })
            .collect();
        for (t, h) in handles.into_iter().enumerate() {
            let want: u64 = (0..500u64).map(|i| i + t as u64 + i * 5).sum();
            assert_eq!(h.join().unwrap(), want);
        }
    }

    #[test]
    fn a_panic_in_either_half_reaches_the_caller_after_both_finish() {
        for second in [false, true] {
            let mut other_ran = false;
            let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                if second {
                    join(|| other_ran = true, || panic!("second half"))
                } else {
                    join(|| panic!("first half"), || other_ran = true)
                }
            }));
            assert!(r.is_err());
            assert!(other_ran, "the other half still ran");
        }
        // The partner still serves after a panic, and after parking.
        std::thread::sleep(super::SPIN * 3);
        assert_eq!(join(|| 1, || 2), (1, 2));
    }
}
