use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use shading::pipeline::Progress;

/// An indicatif bar on stderr when it is a terminal; hidden otherwise.
/// indicatif rate-limits redraws, and tiles report in batches, so the bar
/// costs nothing measurable.
pub struct Bar(ProgressBar);

impl Bar {
    pub fn new(hidden: bool) -> Self {
        let bar = ProgressBar::hidden();
        if !hidden {
            bar.set_draw_target(ProgressDrawTarget::stderr_with_hz(10));
        }
        bar.set_style(
            ProgressStyle::with_template(
                "{spinner} {bar:40} {percent:>3}% {elapsed_precise} eta {eta}",
            )
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
        );
        Bar(bar)
    }
}

impl Progress for Bar {
    fn start(&self, total_pixels: u64) {
        self.0.set_length(total_pixels);
    }

    fn advance(&self, pixels: u64) {
        self.0.inc(pixels);
    }

    fn finish(&self) {
        self.0.finish_and_clear();
    }
}
