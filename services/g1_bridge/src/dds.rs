//! The Unitree DDS side: a Cyclone DDS participant with `rt/lowstate` and `rt/secondary_imu` readers and an
//! `rt/lowcmd` writer.
//!
//! Why Cyclone (the `cyclonedds` crate, statically linked) and not the pure-Rust `rustdds`: both interoperate with
//! Cyclone and have the same round-trip latency on loopback (shared/notes/dds_interop.md), but the robot runs
//! Cyclone, so the bridge uses the very same RTPS implementation (fragmentation of the 2 KB LowState_, XCDR1/XCDR2
//! handling, discovery); it costs half the CPU and a quarter of the memory of rustdds, and rustdds 0.15.1 drops XCDR2
//! samples and has a broken mio-0.6 wake-up path. The price is cmake at build time and a young FFI wrapper; the
//! safe wrapper is used for entities and writing, and three C calls are made directly (below).
//!
//! Receiving takes the raw serialized sample (`dds_takecdr`) into a preallocated buffer and decodes it with
//! [`crate::codec`], which checks the CRC over the C image: the bridge sees exactly the bytes the robot sent.
//! Sending uses Cyclone's serializer on the derived type (checked byte-identical to our encoder in the tests).

use crate::codec::{ImuState, LowCmd, LowState, ENCAP_LEN, LOWSTATE_CDR_SIZE};
use crate::config::DdsConfig;
use cyclonedds::{
    DataReader, DataWriter, DdsEntity, DomainParticipant, Publisher, QosBuilder, Subscriber, Topic,
};
use cyclonedds_rust_sys as sys;
use std::ffi::CString;

#[derive(Debug, thiserror::Error)]
pub enum DdsError {
    #[error("DDS {what}: {source}")]
    Dds {
        what: &'static str,
        source: cyclonedds::DdsError,
    },
    #[error("DDS {what} failed with return code {code}")]
    Code { what: &'static str, code: i32 },
    #[error("invalid network interface name {0:?}")]
    Interface(String),
}

fn ctx(what: &'static str) -> impl FnOnce(cyclonedds::DdsError) -> DdsError {
    move |source| DdsError::Dds { what, source }
}

/// Cyclone configuration restricting the domain to one interface, in the form the Unitree SDK writes.
pub fn cyclone_config_xml(interface: &str) -> String {
    format!(
        "<CycloneDDS><Domain id=\"any\"><General><Interfaces>\
         <NetworkInterface name=\"{interface}\" priority=\"default\" multicast=\"default\"/>\
         </Interfaces></General></Domain></CycloneDDS>"
    )
}

/// An explicitly created Cyclone domain (deleted when dropped, after the participant).
struct DomainGuard(sys::dds_entity_t);

impl Drop for DomainGuard {
    fn drop(&mut self) {
        // SAFETY: the handle came from dds_create_domain and is deleted exactly once; Cyclone validates handles and
        // returns an error code for stale ones rather than touching freed memory.
        unsafe {
            sys::dds_delete(self.0);
        }
    }
}

/// Samples taken per `dds_takecdr` call; with KEEP_LAST 1 there is at most one, the rest is slack.
const TAKE_BATCH: usize = 4;

/// A reader's raw take path: a read condition on a waitset, and preallocated sample slots.
struct RawReader {
    reader: sys::dds_entity_t,
    slots: [*mut sys::ddsi_serdata; TAKE_BATCH],
    infos: [sys::dds_sample_info_t; TAKE_BATCH],
}

impl RawReader {
    fn new(reader: sys::dds_entity_t) -> Self {
        // SAFETY: dds_sample_info_t is a plain C struct of integers and bools, for which all-zero is valid.
        let infos = unsafe { std::mem::zeroed() };
        Self {
            reader,
            slots: [std::ptr::null_mut(); TAKE_BATCH],
            infos,
        }
    }

    /// Takes every available sample, handing the serialized bytes (encapsulation header included) of each valid one
    /// to `f`. `buf` is reused; a sample larger than it is reported with its true length and truncated content.
    fn drain(
        &mut self,
        buf: &mut [u8],
        mut f: impl FnMut(&[u8], usize),
    ) -> Result<usize, DdsError> {
        let mut total = 0;
        loop {
            // SAFETY: slots/infos are arrays of TAKE_BATCH elements owned by self; Cyclone writes at most `maxs`
            // entries and transfers one serdata reference per returned sample to us.
            let n = unsafe {
                sys::dds_takecdr(
                    self.reader,
                    self.slots.as_mut_ptr(),
                    TAKE_BATCH as u32,
                    self.infos.as_mut_ptr(),
                    sys::DDS_ANY_STATE,
                )
            };
            if n < 0 {
                return Err(DdsError::Code {
                    what: "take",
                    code: n,
                });
            }
            let n = n as usize;
            for i in 0..n {
                let sd = self.slots[i];
                if sd.is_null() {
                    continue;
                }
                // SAFETY: `sd` is a valid serdata we hold a reference to (returned by dds_takecdr); we copy at most
                // `buf.len()` bytes into `buf` and release our reference exactly once.
                unsafe {
                    if self.infos[i].valid_data {
                        let size = sys::ddsi_serdata_size(sd) as usize;
                        let copy = size.min(buf.len());
                        sys::ddsi_serdata_to_ser(sd, 0, copy, buf.as_mut_ptr().cast());
                        f(&buf[..copy], size);
                        total += 1;
                    }
                    sys::ddsi_serdata_unref(sd);
                }
                self.slots[i] = std::ptr::null_mut();
            }
            if n < TAKE_BATCH {
                return Ok(total);
            }
        }
    }
}

/// What a [`DdsTransport::poll`] found.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
pub struct PollCounts {
    /// LowState frames received (valid or not).
    pub lowstate: usize,
    pub imu: usize,
}

pub struct DdsTransport {
    // Field order is drop order: the readers and writer go before their participant, the participant before the
    // domain it joined.
    state_reader: DataReader<LowState>,
    _imu_reader: DataReader<ImuState>,
    cmd_writer: DataWriter<LowCmd>,
    _subscriber: Subscriber,
    _publisher: Publisher,
    _topics: (Topic<LowState>, Topic<ImuState>, Topic<LowCmd>),
    raw_state: RawReader,
    raw_imu: RawReader,
    waitset: sys::dds_entity_t,
    participant: DomainParticipant,
    _domain: Option<DomainGuard>,
    buf: Box<[u8]>,
}

// SAFETY: the raw serdata pointers in RawReader are only non-null inside `drain` (never shared across threads);
// Cyclone entities are handles usable from any thread.
unsafe impl Send for DdsTransport {}

impl DdsTransport {
    pub fn new(cfg: &DdsConfig) -> Result<Self, DdsError> {
        let domain = match &cfg.interface {
            Some(iface) => {
                if iface.is_empty()
                    || !iface
                        .chars()
                        .all(|c| c.is_ascii_alphanumeric() || "._-:@".contains(c))
                {
                    return Err(DdsError::Interface(iface.clone()));
                }
                let xml = CString::new(cyclone_config_xml(iface))
                    .map_err(|_| DdsError::Interface(iface.clone()))?;
                // SAFETY: `xml` is a NUL-terminated string that outlives the call; Cyclone copies what it needs.
                let d = unsafe { sys::dds_create_domain(cfg.domain_id, xml.as_ptr()) };
                if d < 0 {
                    return Err(DdsError::Code {
                        what: "create domain (already created in this process?)",
                        code: d,
                    });
                }
                Some(DomainGuard(d))
            }
            // No interface: Cyclone's defaults or CYCLONEDDS_URI, like the SDK without an interface name.
            None => None,
        };
        let participant =
            DomainParticipant::new(cfg.domain_id).map_err(ctx("create participant"))?;
        let subscriber = Subscriber::new(&participant).map_err(ctx("create subscriber"))?;
        let publisher = Publisher::new(&participant).map_err(ctx("create publisher"))?;
        let t_state = Topic::<LowState>::new(&participant, &cfg.lowstate_topic)
            .map_err(ctx("create topic"))?;
        let t_imu = Topic::<ImuState>::new(&participant, &cfg.secondary_imu_topic)
            .map_err(ctx("create topic"))?;
        let t_cmd =
            Topic::<LowCmd>::new(&participant, &cfg.lowcmd_topic).map_err(ctx("create topic"))?;
        // Readers: best-effort, latest sample wins (a best-effort reader matches both kinds of writer).
        let rq = QosBuilder::new()
            .best_effort()
            .keep_last(1)
            .build()
            .map_err(ctx("build QoS"))?;
        // Writer: reliable so that it also matches a reliable reader on the robot; KEEP_LAST 1 never blocks.
        let wq = QosBuilder::new()
            .reliable()
            .keep_last(1)
            .build()
            .map_err(ctx("build QoS"))?;
        let state_reader =
            DataReader::with_qos(&subscriber, &t_state, Some(&rq)).map_err(ctx("create reader"))?;
        let imu_reader =
            DataReader::with_qos(&subscriber, &t_imu, Some(&rq)).map_err(ctx("create reader"))?;
        let cmd_writer =
            DataWriter::with_qos(&publisher, &t_cmd, Some(&wq)).map_err(ctx("create writer"))?;

        // SAFETY: plain handle-based C calls on entities created above; errors come back as negative codes.
        let waitset = unsafe {
            let ws = sys::dds_create_waitset(participant.entity());
            if ws < 0 {
                return Err(DdsError::Code {
                    what: "create waitset",
                    code: ws,
                });
            }
            for (i, r) in [state_reader.entity(), imu_reader.entity()]
                .into_iter()
                .enumerate()
            {
                let cond = sys::dds_create_readcondition(r, sys::DDS_ANY_STATE);
                if cond < 0 {
                    return Err(DdsError::Code {
                        what: "create read condition",
                        code: cond,
                    });
                }
                let rc = sys::dds_waitset_attach(ws, cond, i as sys::dds_attach_t);
                if rc < 0 {
                    return Err(DdsError::Code {
                        what: "attach read condition",
                        code: rc,
                    });
                }
            }
            ws
        };
        Ok(Self {
            raw_state: RawReader::new(state_reader.entity()),
            raw_imu: RawReader::new(imu_reader.entity()),
            state_reader,
            _imu_reader: imu_reader,
            cmd_writer,
            _subscriber: subscriber,
            _publisher: publisher,
            _topics: (t_state, t_imu, t_cmd),
            waitset,
            participant,
            _domain: domain,
            // Room for LowState_ plus Cyclone's alignment padding and more: a larger sample is still counted.
            buf: vec![0u8; 2 * (ENCAP_LEN + LOWSTATE_CDR_SIZE)].into_boxed_slice(),
        })
    }

    /// Blocks until a sample is available on either reader or `timeout_ns` passes (0 polls).
    pub fn wait(&self, timeout_ns: i64) -> Result<bool, DdsError> {
        let mut xs: [sys::dds_attach_t; 2] = [0; 2];
        // SAFETY: `xs` has room for the 2 attached conditions, its length is passed alongside.
        let n = unsafe {
            sys::dds_waitset_wait(self.waitset, xs.as_mut_ptr(), xs.len(), timeout_ns.max(0))
        };
        if n < 0 {
            return Err(DdsError::Code {
                what: "waitset wait",
                code: n,
            });
        }
        Ok(n > 0)
    }

    /// Takes all pending samples: `on_state` gets each LowState_ frame's serialized bytes, `on_imu` each
    /// secondary-IMU frame's.
    pub fn poll(
        &mut self,
        mut on_state: impl FnMut(&[u8]),
        mut on_imu: impl FnMut(&[u8]),
    ) -> Result<PollCounts, DdsError> {
        let lowstate = self.raw_state.drain(&mut self.buf, |b, _| on_state(b))?;
        let imu = self.raw_imu.drain(&mut self.buf, |b, _| on_imu(b))?;
        Ok(PollCounts { lowstate, imu })
    }

    pub fn write(&self, cmd: &LowCmd) -> Result<(), DdsError> {
        self.cmd_writer.write(cmd).map_err(ctx("write rt/lowcmd"))
    }

    /// Number of matched `rt/lowcmd` readers (the robot, or the peer in tests).
    pub fn lowcmd_subscribers(&self) -> usize {
        self.cmd_writer
            .matched_subscriptions()
            .map(|v| v.len())
            .unwrap_or(0)
    }

    /// Number of matched `rt/lowstate` writers.
    pub fn lowstate_publishers(&self) -> usize {
        self.state_reader
            .matched_publications()
            .map(|v| v.len())
            .unwrap_or(0)
    }

    pub fn participant(&self) -> &DomainParticipant {
        &self.participant
    }
}
