//! How a process's threads share the CPU: SCHED_FIFO for the 1 kHz loops where the host
//! allows it, locked memory for them, and a lower weight (nice) for the batch work beside them
//! (ray casting, perception, planning), which any thread may take for itself. Refusals (no
//! privileges, no RT kernel) are returned for the caller to log, never fatal: the simulation
//! backend runs without them, only with more jitter.

/// Priority asked for a 1 kHz thread (libfranka's default is 80 as well).
pub const LOOP_PRIORITY: i32 = 80;

/// Nice value of batch threads beside a 1 kHz loop where the loops cannot get SCHED_FIFO
/// ([`fifo_permitted`]): a tenth of a normal thread's CFS weight, so that a waking loop thread
/// at normal priority still preempts them.
pub const BATCH_NICE: i32 = 10;

fn check(rc: libc::c_int) -> Result<(), std::io::Error> {
    if rc == 0 {
        Ok(())
    } else {
        Err(std::io::Error::last_os_error())
    }
}

/// Puts the calling thread under SCHED_FIFO at `priority`.
pub fn set_fifo(priority: i32) -> Result<(), std::io::Error> {
    let param = libc::sched_param {
        sched_priority: priority,
    };
    // SAFETY: `param` is a valid sched_param; thread 0 is the calling thread.
    check(unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) })
}

/// Whether this host lets a thread of this process take SCHED_FIFO (privileges, RLIMIT_RTPRIO,
/// the kernel's RT throttling): asked of a short-lived probe thread, so the caller's own
/// scheduling is untouched. Where it does, the 1 kHz loops preempt everything else and the
/// batch work beside them needs no lower weight ([`BATCH_NICE`]), which would only starve it
/// on a host loaded by other programs; where it does not, the lower weight is what keeps a
/// waking loop ahead.
pub fn fifo_permitted() -> bool {
    std::thread::Builder::new()
        .name("fifo-probe".into())
        .spawn(|| set_fifo(1).is_ok())
        .ok()
        .and_then(|probe| probe.join().ok())
        .unwrap_or(false)
}

/// Locks the process's current and future pages in memory (no page faults in the loop).
pub fn lock_memory() -> Result<(), std::io::Error> {
    // SAFETY: plain system call with constant flags.
    check(unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) })
}

/// Sets the calling thread's nice value (threads it spawns afterwards inherit it). Linux
/// applies `setpriority(PRIO_PROCESS, 0, ..)` to the calling thread only, which is what a
/// render thread beside a physics thread of the same process needs. Raising the priority
/// (a value below the current one) needs privileges.
pub fn set_thread_nice(nice: i32) -> Result<(), std::io::Error> {
    // SAFETY: plain system call; `who` 0 is the calling thread.
    check(unsafe { libc::setpriority(libc::PRIO_PROCESS, 0, nice) })
}

/// The calling thread's nice value.
pub fn thread_nice() -> Result<i32, std::io::Error> {
    // getpriority returns -1 both as a value and as an error: errno tells them apart.
    // SAFETY: errno is thread-local; plain system call.
    unsafe {
        *libc::__errno_location() = 0;
        let v = libc::getpriority(libc::PRIO_PROCESS, 0);
        if v == -1 && *libc::__errno_location() != 0 {
            return Err(std::io::Error::last_os_error());
        }
        Ok(v)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_thread_lowers_its_own_priority_and_not_its_siblings() {
        let before = thread_nice().unwrap();
        let lowered = std::thread::spawn(move || {
            set_thread_nice(before + 5).unwrap();
            thread_nice().unwrap()
        })
        .join()
        .unwrap();
        assert_eq!(lowered, (before + 5).min(19));
        assert_eq!(
            thread_nice().unwrap(),
            before,
            "the caller's thread was lowered too"
        );
    }
}
