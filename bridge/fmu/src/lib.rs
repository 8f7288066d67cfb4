//! The flexible GTM plant as an FMI 2.0 and 3.0 co-simulation FMU: the C interface.
//!
//! Every `fmi2…` function of the standard is exported (FMI 2.0, sections 2.1 and 4.2), and
//! every `fmi3…` one ([`fmi3`]): one library serves both archives `gtm fmu` packs. Each
//! one checks its pointers, runs inside `catch_unwind` (a panic is reported as fmi2Fatal, never
//! unwinds into the importer) and reports every refused call through the importer's logger
//! with the instance name. The behaviour lives in [`instance`]; the variables and
//! `modelDescription.xml` in [`description`]; the archive in [`package`] (`gtm fmu --out gtm.fmu`).
//!
//! Not supported, and said so in `modelDescription.xml` (the calls return fmi2Error): FMU
//! state get/set and serialization, directional derivatives, input derivatives (no
//! interpolation of inputs; they are held over each step), output derivatives, asynchronous
//! steps (fmi2CancelStep, fmi2GetStatus…). Boolean variables: there are none.

pub mod description;
pub mod fmi3;
pub mod instance;
pub mod package;
pub mod zip;

use std::ffi::{c_char, c_int, c_void, CStr, CString};
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::PathBuf;

use instance::{error, FmuError, Instance, Status};

/// The importer's logger: (environment, instance name, status, category, message, ...).
type Fmi2Logger = unsafe extern "C" fn(*mut c_void, *const c_char, c_int, *const c_char, *const c_char, ...);

/// fmi2CallbackFunctions.
#[repr(C)]
#[derive(Clone, Copy)]
pub struct CallbackFunctions {
    logger: Option<Fmi2Logger>,
    allocate_memory: Option<unsafe extern "C" fn(usize, usize) -> *mut c_void>,
    free_memory: Option<unsafe extern "C" fn(*mut c_void)>,
    step_finished: Option<unsafe extern "C" fn(*mut c_void, c_int)>,
    component_environment: *mut c_void,
}

/// FMI 3.0's logMessage callback: (environment, status, category, message).
pub(crate) type LogMessage = unsafe extern "C" fn(*mut c_void, c_int, *const c_char, *const c_char);

/// The importer's logger, of either version.
#[derive(Clone, Copy)]
pub(crate) enum Logger {
    /// FMI 2.0's callbacks (printf-style logger).
    Fmi2(CallbackFunctions),
    /// FMI 3.0's logMessage and instance environment.
    Fmi3(Option<LogMessage>, *mut c_void),
}

/// What an fmi2Component (an fmi3Instance) points to.
pub(crate) struct Component {
    pub(crate) name: CString,
    pub(crate) logger: Logger,
    pub(crate) logging_on: bool,
    pub(crate) instance: Instance,
    /// Strings handed out by fmi2GetString, valid until the next call.
    pub(crate) strings: Vec<CString>,
}

impl Component {
    /// Sends `message` to the importer's logger, as the format string itself with every '%'
    /// doubled: importers that format it (C printf) print it as is, and those that do not
    /// (FMPy, which cannot read C varargs) still see the message.
    pub(crate) fn log(&self, status: Status, category: &str, message: &str) {
        let message = message.replace('\0', " ");
        match self.logger {
            Logger::Fmi2(callbacks) => {
                let Some(logger) = callbacks.logger else { return };
                let (Ok(category), Ok(format)) =
                    (CString::new(category), CString::new(message.replace('%', "%%")))
                else {
                    return;
                };
                // SAFETY: the importer's logger, called with valid NUL-terminated strings and a
                // format without conversions (no arguments follow).
                unsafe {
                    logger(
                        callbacks.component_environment,
                        self.name.as_ptr(),
                        status as c_int,
                        category.as_ptr(),
                        format.as_ptr(),
                    )
                };
            }
            Logger::Fmi3(Some(log), environment) => {
                let (Ok(category), Ok(message)) = (CString::new(category), CString::new(message)) else {
                    return;
                };
                // SAFETY: the importer's logMessage with valid NUL-terminated strings.
                unsafe { log(environment, status as c_int, category.as_ptr(), message.as_ptr()) };
            }
            Logger::Fmi3(None, _) => {}
        }
    }

    /// Refuses the call with `message` (logged): fmi2Error.
    pub(crate) fn refuse(&self, message: impl Into<String>) -> Status {
        self.report::<()>(Err(error(message)))
    }

    /// The status of `result`, its error logged.
    pub(crate) fn report<T>(&self, result: Result<T, FmuError>) -> Status {
        match result {
            Ok(_) => Status::Ok,
            Err(e) => {
                self.log(e.status, "logStatusError", &e.message);
                e.status
            }
        }
    }
}

/// Runs `f` on the component behind `c`: fmi2Error for a null component, fmi2Fatal for a panic.
///
/// # Safety
/// `c` is null or a component this library's fmi2Instantiate or fmi3InstantiateCoSimulation
/// returned and fmi2FreeInstance / fmi3FreeInstance has not freed, and no other FMI call on
/// it runs at the same time (what the FMI standards ask of an importer: it passes the instance
/// back unchanged, never after freeing it, one call at a time). Every exported function that
/// takes an instance passes this contract on to its caller, the importer.
pub(crate) unsafe fn with(c: *mut c_void, f: impl FnOnce(&mut Component) -> Status) -> c_int {
    if c.is_null() {
        return Status::Error as c_int;
    }
    // SAFETY: a non-null fmi2Component is the pointer fmi2Instantiate returned (FMI 2.0: the
    // importer passes it back unchanged and never after fmi2FreeInstance), and FMI calls on
    // one instance are not concurrent.
    let component = unsafe { &mut *(c as *mut Component) };
    catch_unwind(AssertUnwindSafe(|| f(component))).unwrap_or(Status::Fatal) as c_int
}

/// A C string argument, or None for null or non-UTF-8.
///
/// # Safety
/// `s` is null or a NUL-terminated string valid for the call.
pub(crate) unsafe fn text<'a>(s: *const c_char) -> Option<&'a str> {
    if s.is_null() {
        None
    } else {
        // SAFETY: as the caller promises.
        unsafe { CStr::from_ptr(s) }.to_str().ok()
    }
}

/// A slice argument of `n` values (empty for n = 0, None for a null pointer with n > 0).
///
/// # Safety
/// `p` points to `n` valid values, or n = 0.
pub(crate) unsafe fn values<'a, T>(p: *const T, n: usize) -> Option<&'a [T]> {
    if n == 0 {
        Some(&[])
    } else if p.is_null() {
        None
    } else {
        // SAFETY: as the caller promises.
        Some(unsafe { std::slice::from_raw_parts(p, n) })
    }
}

/// The same for an output array.
///
/// # Safety
/// `p` points to `n` writable values, or n = 0.
pub(crate) unsafe fn values_mut<'a, T>(p: *mut T, n: usize) -> Option<&'a mut [T]> {
    if n == 0 {
        Some(&mut [])
    } else if p.is_null() {
        None
    } else {
        // SAFETY: as the caller promises.
        Some(unsafe { std::slice::from_raw_parts_mut(p, n) })
    }
}

/// The directory of a `file:` resource URI (percent-decoded).
pub fn resource_directory(uri: &str) -> Option<PathBuf> {
    let rest = uri.strip_prefix("file:")?;
    let path = rest.strip_prefix("//localhost").or_else(|| rest.strip_prefix("//")).unwrap_or(rest);
    let bytes = path.as_bytes();
    let mut decoded = Vec::with_capacity(bytes.len());
    let mut k = 0;
    while k < bytes.len() {
        if bytes[k] == b'%' {
            let hex = std::str::from_utf8(bytes.get(k + 1..k + 3)?).ok()?;
            decoded.push(u8::from_str_radix(hex, 16).ok()?);
            k += 3;
        } else {
            decoded.push(bytes[k]);
            k += 1;
        }
    }
    Some(PathBuf::from(String::from_utf8(decoded).ok()?))
}

pub(crate) const NULL_ARGUMENT: &str = "a null pointer where an array was expected";

#[no_mangle]
pub extern "C" fn fmi2GetTypesPlatform() -> *const c_char {
    c"default".as_ptr()
}

#[no_mangle]
pub extern "C" fn fmi2GetVersion() -> *const c_char {
    c"2.0".as_ptr()
}

/// fmi2Instantiate: a co-simulation instance, or null (with a logged reason) for another FMU
/// type, a GUID of another build, or missing callbacks.
///
/// # Safety
/// The arguments are as FMI 2.0 specifies: strings NUL-terminated or null, `functions` null
/// or valid.
#[no_mangle]
pub unsafe extern "C" fn fmi2Instantiate(
    instance_name: *const c_char,
    fmu_type: c_int,
    guid: *const c_char,
    resource_location: *const c_char,
    functions: *const CallbackFunctions,
    _visible: c_int,
    logging_on: c_int,
) -> *mut c_void {
    catch_unwind(|| {
        if functions.is_null() {
            return std::ptr::null_mut();
        }
        // SAFETY: a valid callback struct, copied (FMI 2.0 lets the importer free it after).
        let callbacks = unsafe { *functions };
        // SAFETY: NUL-terminated strings or null, as FMI 2.0 requires.
        let name = unsafe { text(instance_name) }.unwrap_or("gtm");
        let mut component = Component {
            name: CString::new(name).unwrap_or_default(),
            logger: Logger::Fmi2(callbacks),
            logging_on: logging_on != 0,
            instance: Instance::new(None),
            strings: Vec::new(),
        };
        // SAFETY: as above.
        let (guid, resources) = unsafe { (text(guid), text(resource_location)) };
        let refuse = |c: &Component, why: String| {
            c.log(Status::Error, "logStatusError", &format!("fmi2Instantiate: {why}"));
            std::ptr::null_mut()
        };
        if fmu_type != 1 {
            return refuse(&component, format!("FMU type {fmu_type}: only co-simulation (1) is provided"));
        }
        let expected = crate::description::guid();
        if guid != Some(expected.as_str()) {
            return refuse(&component, format!("GUID {guid:?} is not this FMU's {expected}"));
        }
        let directory = resources.and_then(resource_directory);
        if resources.is_some() && directory.is_none() {
            return refuse(&component, format!("resource location {resources:?} is not a file: URI"));
        }
        component.instance = Instance::new(directory);
        Box::into_raw(Box::new(component)) as *mut c_void
    })
    .unwrap_or(std::ptr::null_mut())
}

/// fmi2FreeInstance.
///
/// # Safety
/// `c` is null or a component from fmi2Instantiate not freed yet.
#[no_mangle]
pub unsafe extern "C" fn fmi2FreeInstance(c: *mut c_void) {
    if !c.is_null() {
        // SAFETY: the pointer fmi2Instantiate made with Box::into_raw, freed once.
        let component = unsafe { Box::from_raw(c as *mut Component) };
        let _ = catch_unwind(AssertUnwindSafe(move || drop(component)));
    }
}

/// fmi2SetDebugLogging (the categories are not filtered: errors are always logged).
///
/// # Safety
/// `c` as [`with`]'s: null or a live instance of this library.
#[no_mangle]
pub unsafe extern "C" fn fmi2SetDebugLogging(
    c: *mut c_void,
    logging_on: c_int,
    _n: usize,
    _categories: *const *const c_char,
) -> c_int {
    with(c, |c| {
        c.logging_on = logging_on != 0;
        Status::Ok
    })
}

/// fmi2SetupExperiment (the tolerance is not used: the integrator is fixed-step).
///
/// # Safety
/// `c` as [`with`]'s: null or a live instance of this library.
#[no_mangle]
pub unsafe extern "C" fn fmi2SetupExperiment(
    c: *mut c_void,
    _tolerance_defined: c_int,
    _tolerance: f64,
    start_time: f64,
    stop_time_defined: c_int,
    stop_time: f64,
) -> c_int {
    with(c, |c| {
        let stop = (stop_time_defined != 0).then_some(stop_time);
        let r = c.instance.setup_experiment(start_time, stop);
        c.report(r)
    })
}

/// fmi2EnterInitializationMode.
///
/// # Safety
/// `c` as [`with`]'s: null or a live instance of this library.
#[no_mangle]
pub unsafe extern "C" fn fmi2EnterInitializationMode(c: *mut c_void) -> c_int {
    with(c, |c| {
        let r = c.instance.enter_initialization();
        c.report(r)
    })
}

/// fmi2ExitInitializationMode: builds the model and trims it.
///
/// # Safety
/// `c` as [`with`]'s: null or a live instance of this library.
#[no_mangle]
pub unsafe extern "C" fn fmi2ExitInitializationMode(c: *mut c_void) -> c_int {
    with(c, |c| {
        let r = c.instance.exit_initialization();
        if r.is_ok() && c.logging_on {
            c.log(Status::Ok, "logAll", "fmi2ExitInitializationMode: model built and trimmed");
        }
        c.report(r)
    })
}

/// fmi2Terminate.
///
/// # Safety
/// `c` as [`with`]'s: null or a live instance of this library.
#[no_mangle]
pub unsafe extern "C" fn fmi2Terminate(c: *mut c_void) -> c_int {
    with(c, |c| {
        let r = c.instance.terminate();
        c.report(r)
    })
}

/// fmi2Reset.
///
/// # Safety
/// `c` as [`with`]'s: null or a live instance of this library.
#[no_mangle]
pub unsafe extern "C" fn fmi2Reset(c: *mut c_void) -> c_int {
    with(c, |c| {
        c.instance.reset();
        Status::Ok
    })
}

/// Applies `f` to each (value reference, value) pair; the first error stops.
pub(crate) fn each<V, R>(
    c: &mut Component,
    refs: Option<&[u32]>,
    vals: Option<V>,
    mut f: impl FnMut(&mut Instance, u32, usize, &mut V) -> Result<R, FmuError>,
) -> Status {
    let (Some(refs), Some(mut vals)) = (refs, vals) else {
        return c.refuse(NULL_ARGUMENT);
    };
    for (k, r) in refs.iter().enumerate() {
        let result = f(&mut c.instance, *r, k, &mut vals);
        if result.is_err() {
            return c.report(result);
        }
    }
    Status::Ok
}

/// fmi2GetReal.
///
/// # Safety
/// `vr` and `value` hold `n` values. `c` as [`with`]'s.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetReal(c: *mut c_void, vr: *const u32, n: usize, value: *mut f64) -> c_int {
    with(c, |c| {
        // SAFETY: as the caller promises.
        let (refs, out) = unsafe { (values(vr, n), values_mut(value, n)) };
        each(c, refs, out, |i, r, k, out| {
            out[k] = i.get_real(r)?;
            Ok(())
        })
    })
}

/// fmi2GetInteger.
///
/// # Safety
/// `vr` and `value` hold `n` values. `c` as [`with`]'s.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetInteger(
    c: *mut c_void,
    vr: *const u32,
    n: usize,
    value: *mut c_int,
) -> c_int {
    with(c, |c| {
        // SAFETY: as the caller promises.
        let (refs, out) = unsafe { (values(vr, n), values_mut(value, n)) };
        each(c, refs, out, |i, r, k, out| {
            out[k] = i.get_integer(r)?;
            Ok(())
        })
    })
}

/// fmi2GetBoolean: there are no Boolean variables.
///
/// # Safety
/// `vr` holds `n` values. `c` as [`with`]'s.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetBoolean(
    c: *mut c_void,
    vr: *const u32,
    n: usize,
    _value: *mut c_int,
) -> c_int {
    with(c, |c| {
        // SAFETY: as the caller promises.
        let refs = unsafe { values(vr, n) };
        each(c, refs, Some(()), |_, r, _, _| -> Result<(), FmuError> {
            Err(error(format!("fmi2GetBoolean {r}: no Boolean variables")))
        })
    })
}

/// fmi2GetString.
///
/// # Safety
/// `vr` and `value` hold `n` values. `c` as [`with`]'s.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetString(
    c: *mut c_void,
    vr: *const u32,
    n: usize,
    value: *mut *const c_char,
) -> c_int {
    with(c, |c| {
        // SAFETY: as the caller promises.
        let (refs, out) = unsafe { (values(vr, n), values_mut(value, n)) };
        let (Some(refs), Some(out)) = (refs, out) else {
            return c.refuse(NULL_ARGUMENT);
        };
        c.strings.clear();
        for r in refs {
            match c.instance.get_string(*r) {
                Ok(s) => c.strings.push(CString::new(s.replace('\0', " ")).unwrap_or_default()),
                Err(e) => return c.report::<()>(Err(e)),
            }
        }
        for (slot, s) in out.iter_mut().zip(&c.strings) {
            *slot = s.as_ptr();
        }
        Status::Ok
    })
}

/// fmi2SetReal.
///
/// # Safety
/// `vr` and `value` hold `n` values. `c` as [`with`]'s.
#[no_mangle]
pub unsafe extern "C" fn fmi2SetReal(c: *mut c_void, vr: *const u32, n: usize, value: *const f64) -> c_int {
    with(c, |c| {
        // SAFETY: as the caller promises.
        let (refs, vals) = unsafe { (values(vr, n), values(value, n)) };
        each(c, refs, vals, |i, r, k, vals| i.set_real(r, vals[k]))
    })
}

/// fmi2SetInteger.
///
/// # Safety
/// `vr` and `value` hold `n` values. `c` as [`with`]'s.
#[no_mangle]
pub unsafe extern "C" fn fmi2SetInteger(
    c: *mut c_void,
    vr: *const u32,
    n: usize,
    value: *const c_int,
) -> c_int {
    with(c, |c| {
        // SAFETY: as the caller promises.
        let (refs, vals) = unsafe { (values(vr, n), values(value, n)) };
        each(c, refs, vals, |i, r, k, vals| i.set_integer(r, vals[k]))
    })
}

/// fmi2SetBoolean: there are no Boolean variables.
///
/// # Safety
/// `vr` holds `n` values. `c` as [`with`]'s.
#[no_mangle]
pub unsafe extern "C" fn fmi2SetBoolean(
    c: *mut c_void,
    vr: *const u32,
    n: usize,
    _value: *const c_int,
) -> c_int {
    // SAFETY: the same contract as fmi2GetBoolean's.
    unsafe { fmi2GetBoolean(c, vr, n, std::ptr::null_mut()) }
}

/// fmi2SetString.
///
/// # Safety
/// `vr` and `value` hold `n` values, each a NUL-terminated string. `c` as [`with`]'s.
#[no_mangle]
pub unsafe extern "C" fn fmi2SetString(
    c: *mut c_void,
    vr: *const u32,
    n: usize,
    value: *const *const c_char,
) -> c_int {
    with(c, |c| {
        // SAFETY: as the caller promises.
        let (refs, vals) = unsafe { (values(vr, n), values(value, n)) };
        each(c, refs, vals, |i, r, k, vals| {
            // SAFETY: as the caller promises.
            let s = unsafe { text(vals[k]) }
                .ok_or_else(|| error(format!("fmi2SetString {r}: null or not UTF-8")))?;
            i.set_string(r, s)
        })
    })
}

/// fmi2DoStep: whole macro steps of the multi-rate integrator over the communication step,
/// the inputs held.
///
/// # Safety
/// `c` as [`with`]'s: null or a live instance of this library.
#[no_mangle]
pub unsafe extern "C" fn fmi2DoStep(c: *mut c_void, t: f64, h: f64, _no_set_state_prior: c_int) -> c_int {
    with(c, |c| {
        let r = c.instance.do_step(t, h);
        c.report(r)
    })
}

/// A call this FMU does not provide (modelDescription.xml says so): fmi2Error, logged.
///
/// # Safety
/// As [`with`]'s.
pub(crate) unsafe fn unsupported(c: *mut c_void, call: &str) -> c_int {
    with(c, |c| c.refuse(format!("{call}: not provided by this FMU")))
}

/// Not provided (canGetAndSetFMUstate = false).
///
/// # Safety
/// As [`crate::with`]'s: `c` is null or a live instance of this library.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetFMUstate(c: *mut c_void, _state: *mut *mut c_void) -> c_int {
    unsupported(c, "fmi2GetFMUstate")
}

/// Not provided (canGetAndSetFMUstate = false).
///
/// # Safety
/// As [`crate::with`]'s: `c` is null or a live instance of this library.
#[no_mangle]
pub unsafe extern "C" fn fmi2SetFMUstate(c: *mut c_void, _state: *mut c_void) -> c_int {
    unsupported(c, "fmi2SetFMUstate")
}

/// Not provided (canGetAndSetFMUstate = false).
///
/// # Safety
/// As [`crate::with`]'s: `c` is null or a live instance of this library.
#[no_mangle]
pub unsafe extern "C" fn fmi2FreeFMUstate(c: *mut c_void, _state: *mut *mut c_void) -> c_int {
    unsupported(c, "fmi2FreeFMUstate")
}

/// Not provided (canSerializeFMUstate = false).
///
/// # Safety
/// As [`crate::with`]'s: `c` is null or a live instance of this library.
#[no_mangle]
pub unsafe extern "C" fn fmi2SerializedFMUstateSize(
    c: *mut c_void,
    _state: *mut c_void,
    _size: *mut usize,
) -> c_int {
    unsupported(c, "fmi2SerializedFMUstateSize")
}

/// Not provided (canSerializeFMUstate = false).
///
/// # Safety
/// As [`crate::with`]'s: `c` is null or a live instance of this library.
#[no_mangle]
pub unsafe extern "C" fn fmi2SerializeFMUstate(
    c: *mut c_void,
    _state: *mut c_void,
    _bytes: *mut u8,
    _size: usize,
) -> c_int {
    unsupported(c, "fmi2SerializeFMUstate")
}

/// Not provided (canSerializeFMUstate = false).
///
/// # Safety
/// As [`crate::with`]'s: `c` is null or a live instance of this library.
#[no_mangle]
pub unsafe extern "C" fn fmi2DeSerializeFMUstate(
    c: *mut c_void,
    _bytes: *const u8,
    _size: usize,
    _state: *mut *mut c_void,
) -> c_int {
    unsupported(c, "fmi2DeSerializeFMUstate")
}

/// Not provided (providesDirectionalDerivative = false).
///
/// # Safety
/// As [`crate::with`]'s: `c` is null or a live instance of this library.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetDirectionalDerivative(
    c: *mut c_void,
    _unknown: *const u32,
    _n_unknown: usize,
    _known: *const u32,
    _n_known: usize,
    _dv_known: *const f64,
    _dv_unknown: *mut f64,
) -> c_int {
    unsupported(c, "fmi2GetDirectionalDerivative")
}

/// Not provided (canInterpolateInputs = false).
///
/// # Safety
/// As [`crate::with`]'s: `c` is null or a live instance of this library.
#[no_mangle]
pub unsafe extern "C" fn fmi2SetRealInputDerivatives(
    c: *mut c_void,
    _vr: *const u32,
    _n: usize,
    _order: *const c_int,
    _value: *const f64,
) -> c_int {
    unsupported(c, "fmi2SetRealInputDerivatives")
}

/// Not provided (maxOutputDerivativeOrder = 0).
///
/// # Safety
/// As [`crate::with`]'s: `c` is null or a live instance of this library.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetRealOutputDerivatives(
    c: *mut c_void,
    _vr: *const u32,
    _n: usize,
    _order: *const c_int,
    _value: *mut f64,
) -> c_int {
    unsupported(c, "fmi2GetRealOutputDerivatives")
}

/// Not provided: steps are synchronous.
///
/// # Safety
/// As [`crate::with`]'s: `c` is null or a live instance of this library.
#[no_mangle]
pub unsafe extern "C" fn fmi2CancelStep(c: *mut c_void) -> c_int {
    unsupported(c, "fmi2CancelStep")
}

/// Not provided: steps are synchronous.
///
/// # Safety
/// As [`crate::with`]'s: `c` is null or a live instance of this library.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetStatus(c: *mut c_void, _kind: c_int, _value: *mut c_int) -> c_int {
    unsupported(c, "fmi2GetStatus")
}

/// Not provided: steps are synchronous.
///
/// # Safety
/// As [`crate::with`]'s: `c` is null or a live instance of this library.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetRealStatus(c: *mut c_void, _kind: c_int, _value: *mut f64) -> c_int {
    unsupported(c, "fmi2GetRealStatus")
}

/// Not provided: steps are synchronous.
///
/// # Safety
/// As [`crate::with`]'s: `c` is null or a live instance of this library.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetIntegerStatus(c: *mut c_void, _kind: c_int, _value: *mut c_int) -> c_int {
    unsupported(c, "fmi2GetIntegerStatus")
}

/// Not provided: steps are synchronous.
///
/// # Safety
/// As [`crate::with`]'s: `c` is null or a live instance of this library.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetBooleanStatus(c: *mut c_void, _kind: c_int, _value: *mut c_int) -> c_int {
    unsupported(c, "fmi2GetBooleanStatus")
}

/// Not provided: steps are synchronous.
///
/// # Safety
/// As [`crate::with`]'s: `c` is null or a live instance of this library.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetStringStatus(
    c: *mut c_void,
    _kind: c_int,
    _value: *mut *const c_char,
) -> c_int {
    unsupported(c, "fmi2GetStringStatus")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn resource_uris_become_directories() {
        assert_eq!(
            resource_directory("file:///tmp/a%20b/resources"),
            Some(PathBuf::from("/tmp/a b/resources"))
        );
        assert_eq!(resource_directory("file:/tmp/x"), Some(PathBuf::from("/tmp/x")));
        assert_eq!(resource_directory("file://localhost/tmp/x"), Some(PathBuf::from("/tmp/x")));
        assert_eq!(resource_directory("http://example.org/x"), None);
        assert_eq!(resource_directory("file:///tmp/%zz"), None);
    }
}
