//! NumPy's default generator, bit for bit: `numpy.random.default_rng(seed)` is PCG64 seeded
//! through `SeedSequence(seed)`. mpe2 draws its initial states from it (`env.reset(seed=s)`
//! reseeds it with `s`), so [`NumpyRng`] lets `reset(seed)` give exactly mpe2's initial state.
//!
//! Only the draws mpe2's scenarios make are provided: `uniform(low, high)` (one double) and
//! `integers(n)` (Lemire's bounded method over NumPy's buffered 32-bit draws).

const MASK32: u64 = 0xFFFF_FFFF;
const INIT_A: u32 = 0x43b0_d7e5;
const MULT_A: u32 = 0x931e_8875;
const INIT_B: u32 = 0x8b51_f9dd;
const MULT_B: u32 = 0x58f3_8ded;
const MIX_MULT_L: u32 = 0xca01_f9dd;
const MIX_MULT_R: u32 = 0x4973_f715;
const XSHIFT: u32 = 16;
const POOL_SIZE: usize = 4;
const PCG_MULT: u128 = (2_549_297_995_355_413_924u128 << 64) | 4_865_540_595_714_422_341u128;

/// `SeedSequence(seed).generate_state(8, uint32)` for a non-negative integer seed.
fn seed_sequence_words(seed: u64) -> [u32; 8] {
    // The integer's 32-bit words, least significant first (`[0]` for zero).
    let entropy: [u32; 2] = [(seed & MASK32) as u32, (seed >> 32) as u32];
    let n_entropy = if seed >> 32 == 0 { 1 } else { 2 };

    let mut hash_const = INIT_A;
    let mut hashmix = |value: u32| -> u32 {
        let mut v = value ^ hash_const;
        hash_const = hash_const.wrapping_mul(MULT_A);
        v = v.wrapping_mul(hash_const);
        v ^ (v >> XSHIFT)
    };
    let mix = |x: u32, y: u32| -> u32 {
        let r = MIX_MULT_L
            .wrapping_mul(x)
            .wrapping_sub(MIX_MULT_R.wrapping_mul(y));
        r ^ (r >> XSHIFT)
    };

    let mut pool = [0u32; POOL_SIZE];
    for (i, p) in pool.iter_mut().enumerate() {
        *p = hashmix(if i < n_entropy { entropy[i] } else { 0 });
    }
    for src in 0..POOL_SIZE {
        for dst in 0..POOL_SIZE {
            if src != dst {
                let h = hashmix(pool[src]);
                pool[dst] = mix(pool[dst], h);
            }
        }
    }
    // (Entropy beyond the pool size never occurs for a u64 seed.)

    let mut out = [0u32; 8];
    let mut hash_const = INIT_B;
    for (i, o) in out.iter_mut().enumerate() {
        let mut v = pool[i % POOL_SIZE] ^ hash_const;
        hash_const = hash_const.wrapping_mul(MULT_B);
        v = v.wrapping_mul(hash_const);
        *o = v ^ (v >> XSHIFT);
    }
    out
}

/// `numpy.random.Generator(PCG64(seed))`, for the draws mpe2 makes.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct NumpyRng {
    state: u128,
    inc: u128,
    /// NumPy's PCG64 hands out 64-bit draws in two 32-bit halves, low half first.
    buffered: Option<u32>,
}

impl NumpyRng {
    /// `numpy.random.default_rng(seed)`.
    pub fn new(seed: u64) -> Self {
        let w = seed_sequence_words(seed);
        let v: [u64; 4] = std::array::from_fn(|i| w[2 * i] as u64 | ((w[2 * i + 1] as u64) << 32));
        let initstate = ((v[0] as u128) << 64) | v[1] as u128;
        let initseq = ((v[2] as u128) << 64) | v[3] as u128;
        let mut rng = Self {
            state: 0,
            inc: (initseq << 1) | 1,
            buffered: None,
        };
        rng.advance();
        rng.state = rng.state.wrapping_add(initstate);
        rng.advance();
        rng
    }

    #[inline]
    fn advance(&mut self) {
        self.state = self.state.wrapping_mul(PCG_MULT).wrapping_add(self.inc);
    }

    /// The next raw 64-bit output (`bit_generator.random_raw()`): XSL-RR of the stepped state.
    #[inline]
    pub fn next_u64(&mut self) -> u64 {
        self.advance();
        let s = self.state;
        let x = ((s >> 64) as u64) ^ (s as u64);
        x.rotate_right((s >> 122) as u32)
    }

    fn next_u32(&mut self) -> u32 {
        if let Some(v) = self.buffered.take() {
            return v;
        }
        let next = self.next_u64();
        self.buffered = Some((next >> 32) as u32);
        (next & MASK32) as u32
    }

    /// A double in `[0, 1)` with 53 random bits.
    #[inline]
    pub fn next_f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / 9_007_199_254_740_992.0)
    }

    /// `Generator.uniform(low, high)`.
    #[inline]
    pub fn uniform(&mut self, low: f64, high: f64) -> f64 {
        low + (high - low) * self.next_f64()
    }

    /// `Generator.integers(n)`: uniform in `0..n` (`n >= 1`, below 2^32).
    pub fn integers(&mut self, n: u32) -> u32 {
        assert!(n >= 1, "integers needs n >= 1");
        let rng = n - 1;
        if rng == 0 {
            return 0;
        }
        let excl = rng as u64 + 1;
        let mut m = self.next_u32() as u64 * excl;
        let mut leftover = m & MASK32;
        if leftover < excl {
            let threshold = (MASK32 - rng as u64) % excl;
            while leftover < threshold {
                m = self.next_u32() as u64 * excl;
                leftover = m & MASK32;
            }
        }
        (m >> 32) as u32
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Values printed by NumPy 2.4: `default_rng(s).bit_generator.random_raw(2)`,
    /// `default_rng(s).uniform(-1, 1, 2)` and `default_rng(s).integers(3)`.
    #[test]
    fn matches_numpy() {
        for &(seed, raw, unif, int3) in REFERENCE {
            let mut r = NumpyRng::new(seed);
            assert_eq!([r.next_u64(), r.next_u64()], raw, "raw, seed {seed}");
            let mut r = NumpyRng::new(seed);
            assert_eq!(
                [r.uniform(-1.0, 1.0), r.uniform(-1.0, 1.0)],
                unif,
                "uniform, seed {seed}"
            );
            let mut r = NumpyRng::new(seed);
            assert_eq!(r.integers(3), int3, "integers, seed {seed}");
        }
    }

    const REFERENCE: &[(u64, [u64; 2], [f64; 2], u32)] = &[
        (
            0,
            [11749869230777074271, 4976686463289251617],
            [0.2739233746429086, -0.4604265724722594],
            2,
        ),
        (
            1,
            [9441442522235856127, 17532960557476522086],
            [0.023643249400513433, 0.9009273926518706],
            1,
        ),
        (
            7,
            [11530976094092348043, 16550673365885938325],
            [0.25019093320933394, 0.794427601939151],
            2,
        ),
        (
            42,
            [14276969152011380360, 8095878257575067585],
            [0.5479120971119267, -0.12224312049589536],
            0,
        ),
        (
            12345,
            [4193609425186963869, 5843160025838961886],
            [-0.5453279550656607, -0.36648332058049427],
            2,
        ),
        (
            4294967295,
            [4647538520743280031, 4041050679407036418],
            [-0.496112863910007, -0.5618684074262867],
            0,
        ),
        (
            4294967296,
            [16412783775159424549, 10277383025879800780],
            [0.7794775825562685, 0.11427610041245262],
            1,
        ),
        (
            1099511627793,
            [6228537060525065098, 4872258938877250611],
            [-0.32470065875722476, -0.47174862735573675],
            2,
        ),
        (
            18446744073709551615,
            [12544278110101001871, 15593249672699323225],
            [0.3600533579233862, 0.6906235171249486],
            1,
        ),
    ];
}
