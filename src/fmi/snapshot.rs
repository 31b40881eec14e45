//! FMU states: the store of live snapshots of an instance (`fmi2GetFMUstate`,
//! `fmi2SetFMUstate`, `fmi2FreeFMUstate`) and their serialized form
//! (`fmi2SerializedFMUstateSize`, `fmi2SerializeFMUstate`, `fmi2DeSerializeFMUstate`).

use super::instance::{FmiError, FmiFunction, FmiResult, Instance, ModelState, State};
use super::logging::Status;
use super::values::MAX_THREADS;
use super::variables;
use crate::model::params::Solver;

/// An FMU state created by `fmi2GetFMUstate` or `fmi2DeSerializeFMUstate`.
#[derive(Debug)]
pub(super) struct Snapshot {
    pub(super) model: ModelState,
    /// Cached serialized form (between `fmi2SerializedFMUstateSize` and `fmi2SerializeFMUstate`).
    pub(super) serialized: Option<Vec<u8>>,
}

/// Magic bytes at the start of a serialized FMU state.
const STATE_MAGIC: &[u8; 8] = b"AGGLOFMU";
/// Version of the serialized FMU state layout (header and payload). 3: the bonds no longer
/// carry their last loads and lengths (recomputed from the particle state), and the state
/// holds the active solver (explicit or quasi-static).
const STATE_FORMAT_VERSION: u32 = 3;

impl Instance {
    pub(super) fn insert_state(&mut self, model: ModelState) -> usize {
        let snapshot = Box::new(Snapshot {
            model,
            serialized: None,
        });
        let handle = &*snapshot as *const Snapshot as usize;
        self.fmu_states.insert(handle, snapshot);
        handle
    }

    pub(super) fn state_mut(&mut self, handle: usize) -> FmiResult<&mut Snapshot> {
        self.fmu_states
            .get_mut(&handle)
            .map(|b| &mut **b)
            .ok_or_else(|| {
                FmiError::refused(format!(
                    "{handle:#x} is not an FMU state of this instance (never created here, or \
                     already freed)"
                ))
            })
    }

    /// `fmi2GetFMUstate`: a snapshot of the whole model (state machine, parameters, inputs,
    /// time, world). With `existing`, that snapshot is overwritten and its handle returned.
    ///
    /// The quasi-static solver keeps its last factorisation and predictor across steps (work
    /// buffers, not state: a copy of the world starts without them). So that restoring a
    /// state and repeating the same calls gives bitwise the same outputs as the run that
    /// went on after this call, the live world drops them here too; the next quasi-static
    /// step factorises afresh (results move only within the solver's tolerance, and only
    /// relative to a run that never took a state).
    pub fn get_fmu_state(&mut self, existing: Option<usize>) -> FmiResult<usize> {
        self.call(FmiFunction::GetFMUstate, |s| {
            let model = s.model.clone();
            if s.model.active_solver == Solver::QuasiStatic {
                if let Some(world) = s.model.world.as_mut() {
                    // A clone of the world has empty solver caches (see above).
                    *world = world.clone();
                }
            }
            match existing {
                Some(handle) => {
                    let snap = s.state_mut(handle)?;
                    snap.model = model;
                    snap.serialized = None;
                    Ok(handle)
                }
                None => Ok(s.insert_state(model)),
            }
        })
    }

    /// `fmi2SetFMUstate`: restores a snapshot (also out of the Error state). A snapshot
    /// carries its parameters, `structure` included, so it is restored whatever the
    /// instance's current parameters are (they are replaced by the snapshot's).
    pub fn set_fmu_state(&mut self, handle: usize) -> FmiResult<()> {
        self.call(FmiFunction::SetFMUstate, |s| {
            let snapshot = s.state_mut(handle)?.model.clone();
            s.model = snapshot;
            s.log(
                Status::Ok,
                format!(
                    "FMU state restored: t = {} s, state {:?}, structure \"{}\"",
                    s.model.time_s, s.model.state, s.model.structure
                ),
            );
            Ok(())
        })
    }

    /// `fmi2FreeFMUstate`.
    pub fn free_fmu_state(&mut self, handle: usize) -> FmiResult<()> {
        self.call(FmiFunction::FreeFMUstate, |s| {
            s.fmu_states.remove(&handle).map(drop).ok_or_else(|| {
                FmiError::refused(format!(
                    "{handle:#x} is not an FMU state of this instance (never created here, or \
                     already freed)"
                ))
            })
        })
    }

    /// `fmi2SerializedFMUstateSize`.
    pub fn serialized_fmu_state_size(&mut self, handle: usize) -> FmiResult<usize> {
        self.call(FmiFunction::SerializedFMUstateSize, |s| {
            let snap = s.state_mut(handle)?;
            if snap.serialized.is_none() {
                snap.serialized = Some(encode_state(&snap.model)?);
            }
            Ok(snap.serialized.as_ref().map_or(0, Vec::len))
        })
    }

    /// `fmi2SerializeFMUstate`: writes the serialized state into `out`, which must hold at
    /// least the size reported by [`Self::serialized_fmu_state_size`] (a longer buffer is
    /// zero-filled after the state).
    pub fn serialize_fmu_state(&mut self, handle: usize, out: &mut [u8]) -> FmiResult<()> {
        self.call(FmiFunction::SerializeFMUstate, |s| {
            let snap = s.state_mut(handle)?;
            if snap.serialized.is_none() {
                snap.serialized = Some(encode_state(&snap.model)?);
            }
            let bytes = snap.serialized.as_ref().expect("just encoded");
            if out.len() < bytes.len() {
                return Err(FmiError::refused(format!(
                    "buffer of {} bytes given, the serialized FMU state has {} bytes \
                     (fmi2SerializedFMUstateSize)",
                    out.len(),
                    bytes.len()
                )));
            }
            // A larger buffer is accepted; the rest is zero-filled, which
            // fmi2DeSerializeFMUstate accepts as padding.
            let (head, tail) = out.split_at_mut(bytes.len());
            head.copy_from_slice(bytes);
            tail.fill(0);
            Ok(())
        })
    }

    /// `fmi2DeSerializeFMUstate`: a new FMU state from a buffer written by
    /// `fmi2SerializeFMUstate` (possibly in another process). Foreign, truncated or corrupt
    /// buffers are refused.
    pub fn deserialize_fmu_state(&mut self, bytes: &[u8]) -> FmiResult<usize> {
        self.call(FmiFunction::DeSerializeFMUstate, |s| {
            let model = decode_state(bytes).map_err(FmiError::refused)?;
            Ok(s.insert_state(model))
        })
    }
}

/// FNV-1a 64 of `bytes` (the payload checksum).
fn checksum(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325_u64, |h, &b| {
        (h ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3)
    })
}

/// Header: magic, format version (u32 LE), GUID length (u16 LE) and bytes, crate version
/// length (u16 LE) and bytes, payload length (u64 LE), payload checksum (u64 LE); then the
/// postcard payload.
pub(super) fn encode_state(model: &ModelState) -> FmiResult<Vec<u8>> {
    let payload = postcard::to_allocvec(model)
        .map_err(|e| FmiError::refused(format!("cannot serialize the FMU state: {e}")))?;
    let guid = variables::guid();
    let version = env!("CARGO_PKG_VERSION");
    let mut out = Vec::with_capacity(payload.len() + 96);
    out.extend_from_slice(STATE_MAGIC);
    out.extend_from_slice(&STATE_FORMAT_VERSION.to_le_bytes());
    for text in [guid, version] {
        out.extend_from_slice(&(text.len() as u16).to_le_bytes());
        out.extend_from_slice(text.as_bytes());
    }
    out.extend_from_slice(&(payload.len() as u64).to_le_bytes());
    out.extend_from_slice(&checksum(&payload).to_le_bytes());
    out.extend_from_slice(&payload);
    Ok(out)
}

/// A byte reader that reports truncation.
struct Reader<'a> {
    bytes: &'a [u8],
}

impl<'a> Reader<'a> {
    pub(super) fn take(&mut self, n: usize, what: &str) -> Result<&'a [u8], String> {
        if self.bytes.len() < n {
            return Err(format!("the serialized FMU state is truncated ({what})"));
        }
        let (head, tail) = self.bytes.split_at(n);
        self.bytes = tail;
        Ok(head)
    }

    pub(super) fn u16(&mut self, what: &str) -> Result<u16, String> {
        let b = self.take(2, what)?;
        Ok(u16::from_le_bytes([b[0], b[1]]))
    }

    pub(super) fn u32(&mut self, what: &str) -> Result<u32, String> {
        let b = self.take(4, what)?;
        Ok(u32::from_le_bytes(b.try_into().expect("4 bytes")))
    }

    pub(super) fn u64(&mut self, what: &str) -> Result<u64, String> {
        let b = self.take(8, what)?;
        Ok(u64::from_le_bytes(b.try_into().expect("8 bytes")))
    }

    pub(super) fn text(&mut self, what: &str) -> Result<&'a str, String> {
        let n = self.u16(what)? as usize;
        std::str::from_utf8(self.take(n, what)?).map_err(|_| format!("{what} is not UTF-8"))
    }
}

pub(super) fn decode_state(bytes: &[u8]) -> Result<ModelState, String> {
    let mut r = Reader { bytes };
    if r.take(STATE_MAGIC.len(), "magic")? != STATE_MAGIC {
        return Err("not a serialized FMU state of AgglomerateCompression (bad magic)".into());
    }
    let format = r.u32("format version")?;
    if format != STATE_FORMAT_VERSION {
        return Err(format!(
            "serialized FMU state format {format} is not supported (expected {STATE_FORMAT_VERSION})"
        ));
    }
    let guid = r.text("GUID")?;
    if guid != variables::guid() {
        return Err(format!(
            "the serialized FMU state belongs to another model interface (GUID {guid}, this FMU \
             has {})",
            variables::guid()
        ));
    }
    let version = r.text("crate version")?;
    if version != env!("CARGO_PKG_VERSION") {
        return Err(format!(
            "the serialized FMU state was written by agglomerate_fmu {version}, this is {}",
            env!("CARGO_PKG_VERSION")
        ));
    }
    let len = r.u64("payload length")?;
    let sum = r.u64("checksum")?;
    let len = usize::try_from(len).map_err(|_| "payload length too large".to_string())?;
    let payload = r.take(len, "payload")?;
    // A host may pass a larger buffer than fmi2SerializedFMUstateSize asked for;
    // fmi2SerializeFMUstate zero-fills the rest, so only zero padding may follow.
    if let Some(k) = r.bytes.iter().position(|&b| b != 0) {
        return Err(format!(
            "unexpected non-zero byte {k} after the serialized FMU state ({} bytes follow it)",
            r.bytes.len()
        ));
    }
    if checksum(payload) != sum {
        return Err("the serialized FMU state is corrupt (checksum mismatch)".into());
    }
    let (model, rest): (ModelState, &[u8]) = postcard::take_from_bytes(payload)
        .map_err(|e| format!("the serialized FMU state is corrupt: {e}"))?;
    if !rest.is_empty() {
        return Err("the serialized FMU state is corrupt (trailing payload bytes)".into());
    }
    check_model_state(&model)
        .map_err(|e| format!("the serialized FMU state is inconsistent: {e}"))?;
    Ok(model)
}

/// The invariants of a decoded state, checked before it can be restored: a state machine
/// state other than Fatal, valid parameters and inputs, a world (consistent in itself) in
/// every state after initialization.
fn check_model_state(model: &ModelState) -> Result<(), String> {
    if model.state == State::Fatal {
        return Err("it is in the Fatal state".into());
    }
    model.params.validate().map_err(|e| e.to_string())?;
    let u = model.platen_displacement_m;
    if !(u.is_finite() && u >= 0.0) {
        return Err(format!(
            "platen_displacement = {u} m is not finite and >= 0"
        ));
    }
    if let Some(d) = model.input_derivatives {
        if !(d.velocity_m_s.is_finite() && d.acceleration_m_s2.is_finite()) {
            return Err("the input derivatives are not finite".into());
        }
    }
    if !model.time_s.is_finite() || model.stop_time_s.is_some_and(|t| !t.is_finite()) {
        return Err("the time or stop time is not finite".into());
    }
    let settings = &model.settings;
    if settings.threads > MAX_THREADS as u32 {
        return Err(format!(
            "threads = {} is above {MAX_THREADS}",
            settings.threads
        ));
    }
    if !(settings.vtk_interval_s.is_finite() && settings.vtk_interval_s >= 0.0) {
        return Err("vtk_interval is not finite and >= 0".into());
    }
    match (&model.world, model.state) {
        (Some(world), _) => world.check_consistency()?,
        (None, State::StepComplete | State::Terminated) => {
            return Err(format!("no world in state {:?}", model.state))
        }
        (None, _) => {}
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{Params, World};
    use crate::structure::StructureKind;

    fn doublet_state() -> ModelState {
        let params = Params::default();
        let structure = StructureKind::parse("doublet", None)
            .unwrap()
            .build(&params)
            .unwrap();
        let mut m = ModelState::new();
        m.structure = "doublet".into();
        m.world = Some(World::new(&params, &structure).unwrap());
        m.state = State::StepComplete;
        m
    }

    #[test]
    fn a_consistent_state_round_trips() {
        let m = doublet_state();
        let back = decode_state(&encode_state(&m).unwrap()).unwrap();
        assert_eq!(back.state, State::StepComplete);
        assert_eq!(back.structure, "doublet");
    }

    #[test]
    fn inconsistent_states_are_refused_before_use() {
        type Spoil = fn(&mut ModelState);
        let cases: [(&str, Spoil); 6] = [
            ("Fatal", |m| m.state = State::Fatal),
            ("platen_displacement", |m| m.platen_displacement_m = -1.0),
            ("no world", |m| m.world = None),
            ("threads", |m| m.settings.threads = 5000),
            ("particle_radius", |m| m.params.particle_radius_m = -1.0),
            ("input derivatives", |m| {
                m.input_derivatives = Some(super::super::instance::InputDerivatives {
                    velocity_m_s: f64::NAN,
                    acceleration_m_s2: 0.0,
                })
            }),
        ];
        for (what, spoil) in cases {
            let mut m = doublet_state();
            spoil(&mut m);
            let e = decode_state(&encode_state(&m).unwrap()).unwrap_err();
            assert!(
                e.contains("inconsistent") && e.contains(what),
                "{what}: {e}"
            );
        }
    }
}
