//! The calling thread's CPU time, for the examples that time work on a shared machine (wall time alone mixes in other processes).

/// CPU seconds of the calling thread so far.
#[derive(Debug, Clone, Copy)]
pub struct ThreadCpu {
    pub user: f64,
    pub kernel: f64,
}

impl ThreadCpu {
    /// From `/proc/thread-self/stat` (Linux, 100 ticks per second as the
    /// kernel reports them there); zeros where it cannot be read.
    pub fn now() -> ThreadCpu {
        let stat = std::fs::read_to_string("/proc/thread-self/stat").unwrap_or_default();
        // Fields after the command name, which is in parentheses and may hold spaces.
        let rest = stat.rsplit_once(')').map(|(_, r)| r).unwrap_or("");
        let field = |n: usize| rest.split_whitespace().nth(n).and_then(|v| v.parse::<f64>().ok()).unwrap_or(0.0);
        ThreadCpu { user: field(11) / 100.0, kernel: field(12) / 100.0 }
    }

    /// User and kernel seconds together.
    #[allow(dead_code)] // not every example that includes this file reads it
    pub fn total(self) -> f64 {
        self.user + self.kernel
    }
}
