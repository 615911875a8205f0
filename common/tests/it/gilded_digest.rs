//! The gilded room's histogram, bit for bit, as the linear-scan aggregate rendered it.
//!
//! The acceleration structure must change no path: the closest hit is the
//! closest hit and the shadow test the shadow test. A digest of every f64 of
//! a small render (each estimator, Sobol) pins the output, so any change to
//! it is deliberate. The digests were first the linear scan's before the BVH
//! replaced it (unchanged by the BVH); they changed once since, on purpose,
//! when the Gaussian deposit moved to tabulated bin weights and Sobol values
//! to the centres of their 2^-32 intervals (faster; the physics and
//! estimator tests hold with unchanged tolerances); and NEE's once more on
//! 2026-12-24, when a scene of one light stopped drawing a number to pick it
//! (each later draw one dimension earlier) and a sphere light's sampled
//! direction and normal were built unit instead of normalised (a few ulps);
//! the same tests and tolerances hold. Connect's was added later that day
//! (the same bits with its light vertex forced inline, since reverted).
//! All three stayed the same when paths began to end at the window's
//! horizon, which the default 8 ns window puts within reach of these paths
//! (37 % of NEE's deposits in the horizon test's default window fell after it).

use crate::support::{full_frame, settings};
use lux_common::estimator::Estimator;
use lux_common::render::render_unit;
use lux_common::scene::Scene;
use lux_common::settings::RenderSettingsSpec;

fn digest(estimator: Estimator) -> u64 {
    let s = settings(RenderSettingsSpec { width: 32, height: 24, spp: 4, estimator, ..Default::default() });
    let hist = render_unit(&Scene::gilded_room(), &s, &full_frame(&s, 0, 4)).expect("render");
    // FNV-1a over the bit patterns.
    hist.data().iter().fold(0xcbf2_9ce4_8422_2325u64, |h, v| (h ^ v.to_bits()).wrapping_mul(0x0000_0100_0000_01b3))
}

#[test]
fn gilded_room_histogram_is_unchanged() {
    assert_eq!(
        [digest(Estimator::Nee), digest(Estimator::Brute), digest(Estimator::Connect)],
        [858_516_853_616_104_076, 11_023_455_567_119_683_231, 4_054_950_862_092_228_227],
        "the gilded room's render changed"
    );
}
