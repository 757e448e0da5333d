//! The recorder against real iceoryx2 services: every payload type published, recorded,
//! read back bit for bit, its viewer messages valid; files of another layout refused.

mod round_trip;
