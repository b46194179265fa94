//! Real-time facilities: affinity, SCHED_FIFO, mlockall, prefault, absolute-deadline timer, preallocated histograms.
