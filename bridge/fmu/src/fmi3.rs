//! The FMI 3.0 co-simulation interface over the same instances as FMI 2.0's.
//!
//! Variables keep their FMI 2.0 value references (unique across types, as FMI 3.0 requires);
//! Reals are Float64, Integers Int32; `time` (value reference 999) is the independent
//! variable. There is no event mode, no intermediate update, no early return, no clocks: the
//! instance goes from initialization straight into step mode. Every other `fmi3…` function
//! is exported and returns fmi3Error with a logged message.

use std::ffi::{c_char, c_int, c_void, CString};
use std::panic::catch_unwind;

use crate::instance::{Instance, Status};
use crate::{text, unsupported, with, Component, LogMessage, Logger};

#[no_mangle]
pub extern "C" fn fmi3GetVersion() -> *const c_char {
    c"3.0".as_ptr()
}

/// fmi3SetDebugLogging (errors are always logged).
///
/// # Safety
/// As [`crate::with`]'s: `c` is null or a live instance of this library.
#[no_mangle]
pub unsafe extern "C" fn fmi3SetDebugLogging(
    c: *mut c_void,
    logging_on: bool,
    _n: usize,
    _categories: *const *const c_char,
) -> c_int {
    with(c, |c| {
        c.logging_on = logging_on;
        Status::Ok
    })
}

/// Refuses an interface type this FMU does not provide, through the given logger.
fn refuse_instantiation(log: Option<LogMessage>, environment: *mut c_void, why: &str) -> *mut c_void {
    if let (Some(log), Ok(category), Ok(message)) = (log, CString::new("logStatusError"), CString::new(why)) {
        // SAFETY: the importer's logMessage with valid NUL-terminated strings.
        unsafe { log(environment, Status::Error as c_int, category.as_ptr(), message.as_ptr()) };
    }
    std::ptr::null_mut()
}

/// Not provided: model exchange (null, with a logged reason).
#[no_mangle]
pub extern "C" fn fmi3InstantiateModelExchange(
    _name: *const c_char,
    _token: *const c_char,
    _resources: *const c_char,
    _visible: bool,
    _logging_on: bool,
    environment: *mut c_void,
    log: Option<LogMessage>,
) -> *mut c_void {
    refuse_instantiation(log, environment, "fmi3InstantiateModelExchange: only co-simulation is provided")
}

/// Not provided: scheduled execution (null, with a logged reason).
#[no_mangle]
pub extern "C" fn fmi3InstantiateScheduledExecution(
    _name: *const c_char,
    _token: *const c_char,
    _resources: *const c_char,
    _visible: bool,
    _logging_on: bool,
    environment: *mut c_void,
    log: Option<LogMessage>,
) -> *mut c_void {
    refuse_instantiation(
        log,
        environment,
        "fmi3InstantiateScheduledExecution: only co-simulation is provided",
    )
}

/// fmi3InstantiateCoSimulation: an instance, or null (with a logged reason) for another
/// instantiation token, event mode or early return asked.
///
/// # Safety
/// The arguments are as FMI 3.0 specifies: strings NUL-terminated or null.
#[no_mangle]
#[allow(clippy::too_many_arguments)]
pub unsafe extern "C" fn fmi3InstantiateCoSimulation(
    instance_name: *const c_char,
    token: *const c_char,
    resource_path: *const c_char,
    _visible: bool,
    logging_on: bool,
    event_mode_used: bool,
    early_return_allowed: bool,
    _required_intermediate: *const u32,
    _n_required_intermediate: usize,
    environment: *mut c_void,
    log: Option<LogMessage>,
    _intermediate_update: *mut c_void,
) -> *mut c_void {
    catch_unwind(|| {
        // SAFETY: NUL-terminated strings or null, as FMI 3.0 requires.
        let (name, token, resources) = unsafe { (text(instance_name), text(token), text(resource_path)) };
        let refuse = |why: String| {
            refuse_instantiation(log, environment, &format!("fmi3InstantiateCoSimulation: {why}"))
        };
        let expected = crate::description::guid();
        if token != Some(expected.as_str()) {
            return refuse(format!("instantiation token {token:?} is not this FMU's {expected}"));
        }
        if event_mode_used || early_return_allowed {
            return refuse("event mode and early return are not provided (hasEventMode = false)".into());
        }
        let component = Component {
            name: CString::new(name.unwrap_or("gtm")).unwrap_or_default(),
            logger: Logger::Fmi3(log, environment),
            logging_on,
            instance: Instance::new(resources.map(std::path::PathBuf::from)),
            strings: Vec::new(),
        };
        Box::into_raw(Box::new(component)) as *mut c_void
    })
    .unwrap_or(std::ptr::null_mut())
}

/// fmi3FreeInstance.
///
/// # Safety
/// `c` is null or an instance from fmi3InstantiateCoSimulation not freed yet.
#[no_mangle]
pub unsafe extern "C" fn fmi3FreeInstance(c: *mut c_void) {
    // SAFETY: the same contract as fmi2FreeInstance's.
    unsafe { crate::fmi2FreeInstance(c) }
}

/// fmi3EnterInitializationMode (with FMI 2.0's fmi2SetupExperiment folded in).
///
/// # Safety
/// As [`crate::with`]'s: `c` is null or a live instance of this library.
#[no_mangle]
pub unsafe extern "C" fn fmi3EnterInitializationMode(
    c: *mut c_void,
    _tolerance_defined: bool,
    _tolerance: f64,
    start_time: f64,
    stop_time_defined: bool,
    stop_time: f64,
) -> c_int {
    with(c, |c| {
        let stop = stop_time_defined.then_some(stop_time);
        let r = c.instance.setup_experiment(start_time, stop).and_then(|_| c.instance.enter_initialization());
        c.report(r)
    })
}

/// fmi3ExitInitializationMode: builds the model and trims it; the instance is then in step mode.
///
/// # Safety
/// As [`crate::with`]'s: `c` is null or a live instance of this library.
#[no_mangle]
pub unsafe extern "C" fn fmi3ExitInitializationMode(c: *mut c_void) -> c_int {
    with(c, |c| {
        let r = c.instance.exit_initialization();
        c.report(r)
    })
}

/// fmi3EnterStepMode: the instance is already in step mode (no event mode).
///
/// # Safety
/// As [`crate::with`]'s: `c` is null or a live instance of this library.
#[no_mangle]
pub unsafe extern "C" fn fmi3EnterStepMode(c: *mut c_void) -> c_int {
    with(c, |c| {
        if c.instance.phase() == crate::instance::Phase::StepComplete {
            Status::Ok
        } else {
            c.refuse(format!("fmi3EnterStepMode: not allowed in the {:?} phase", c.instance.phase()))
        }
    })
}

/// fmi3Terminate.
///
/// # Safety
/// As [`crate::with`]'s: `c` is null or a live instance of this library.
#[no_mangle]
pub unsafe extern "C" fn fmi3Terminate(c: *mut c_void) -> c_int {
    with(c, |c| {
        let r = c.instance.terminate();
        c.report(r)
    })
}

/// fmi3Reset.
///
/// # Safety
/// As [`crate::with`]'s: `c` is null or a live instance of this library.
#[no_mangle]
pub unsafe extern "C" fn fmi3Reset(c: *mut c_void) -> c_int {
    with(c, |c| {
        c.instance.reset();
        Status::Ok
    })
}

/// Every variable is a scalar: with nValues equal to nValueReferences the call is FMI 2.0's
/// `fmi2_call`; otherwise fmi3Error, logged.
///
/// # Safety
/// As [`crate::with`]'s.
unsafe fn scalars(c: *mut c_void, n: usize, n_values: usize, fmi2_call: impl FnOnce() -> c_int) -> c_int {
    if n == n_values {
        return fmi2_call();
    }
    with(c, |c| c.refuse(format!("{n_values} values for {n} value references: every variable is a scalar")))
}

/// fmi3GetFloat64.
///
/// # Safety
/// `vr` holds `n` values, `value` `n_values`.
#[no_mangle]
pub unsafe extern "C" fn fmi3GetFloat64(
    c: *mut c_void,
    vr: *const u32,
    n: usize,
    value: *mut f64,
    n_values: usize,
) -> c_int {
    // SAFETY: the same contract as fmi2GetReal's.
    scalars(c, n, n_values, || unsafe { crate::fmi2GetReal(c, vr, n, value) })
}

/// fmi3GetInt32.
///
/// # Safety
/// `vr` holds `n` values, `value` `n_values`.
#[no_mangle]
pub unsafe extern "C" fn fmi3GetInt32(
    c: *mut c_void,
    vr: *const u32,
    n: usize,
    value: *mut i32,
    n_values: usize,
) -> c_int {
    // SAFETY: the same contract as fmi2GetInteger's.
    scalars(c, n, n_values, || unsafe { crate::fmi2GetInteger(c, vr, n, value) })
}

/// fmi3GetString.
///
/// # Safety
/// `vr` holds `n` values, `value` `n_values`.
#[no_mangle]
pub unsafe extern "C" fn fmi3GetString(
    c: *mut c_void,
    vr: *const u32,
    n: usize,
    value: *mut *const c_char,
    n_values: usize,
) -> c_int {
    // SAFETY: the same contract as fmi2GetString's.
    scalars(c, n, n_values, || unsafe { crate::fmi2GetString(c, vr, n, value) })
}

/// fmi3SetFloat64.
///
/// # Safety
/// `vr` holds `n` values, `value` `n_values`.
#[no_mangle]
pub unsafe extern "C" fn fmi3SetFloat64(
    c: *mut c_void,
    vr: *const u32,
    n: usize,
    value: *const f64,
    n_values: usize,
) -> c_int {
    // SAFETY: the same contract as fmi2SetReal's.
    scalars(c, n, n_values, || unsafe { crate::fmi2SetReal(c, vr, n, value) })
}

/// fmi3SetInt32.
///
/// # Safety
/// `vr` holds `n` values, `value` `n_values`.
#[no_mangle]
pub unsafe extern "C" fn fmi3SetInt32(
    c: *mut c_void,
    vr: *const u32,
    n: usize,
    value: *const i32,
    n_values: usize,
) -> c_int {
    // SAFETY: the same contract as fmi2SetInteger's.
    scalars(c, n, n_values, || unsafe { crate::fmi2SetInteger(c, vr, n, value) })
}

/// fmi3SetString.
///
/// # Safety
/// `vr` holds `n` values, `value` `n_values` NUL-terminated strings.
#[no_mangle]
pub unsafe extern "C" fn fmi3SetString(
    c: *mut c_void,
    vr: *const u32,
    n: usize,
    value: *const *const c_char,
    n_values: usize,
) -> c_int {
    // SAFETY: the same contract as fmi2SetString's.
    scalars(c, n, n_values, || unsafe { crate::fmi2SetString(c, vr, n, value) })
}

/// fmi3DoStep: whole macro steps over the communication step; never an event, an early
/// return or the end of the simulation.
///
/// # Safety
/// The flag and time pointers are null or writable.
#[no_mangle]
#[allow(clippy::too_many_arguments)]
pub unsafe extern "C" fn fmi3DoStep(
    c: *mut c_void,
    t: f64,
    h: f64,
    _no_set_state_prior: bool,
    event_handling_needed: *mut bool,
    terminate_simulation: *mut bool,
    early_return: *mut bool,
    last_successful_time: *mut f64,
) -> c_int {
    with(c, |c| {
        let r = c.instance.do_step(t, h);
        for flag in [event_handling_needed, terminate_simulation, early_return] {
            if !flag.is_null() {
                // SAFETY: a writable fmi3Boolean, as the caller promises.
                unsafe { *flag = false };
            }
        }
        if !last_successful_time.is_null() {
            // SAFETY: a writable fmi3Float64, as the caller promises.
            unsafe { *last_successful_time = c.instance.time() };
        }
        c.report(r)
    })
}

/// Exports FMI 3.0 functions this FMU does not provide: each returns fmi3Error with a logged
/// message (the arguments after the instance are not read; the C calling convention lets the
/// callee ignore them).
macro_rules! not_provided {
    ($($name:ident),* $(,)?) => {
        $(
            /// Not provided: fmi3Error, logged.
            ///
            /// # Safety
            /// As [`crate::with`]'s.
            #[no_mangle]
            pub unsafe extern "C" fn $name(c: *mut c_void) -> c_int {
                // SAFETY: the caller's contract is `unsupported`'s.
                unsafe { unsupported(c, stringify!($name)) }
            }
        )*
    };
}

not_provided!(
    fmi3EnterEventMode,
    fmi3GetFloat32,
    fmi3GetInt8,
    fmi3GetUInt8,
    fmi3GetInt16,
    fmi3GetUInt16,
    fmi3GetUInt32,
    fmi3GetInt64,
    fmi3GetUInt64,
    fmi3GetBoolean,
    fmi3GetBinary,
    fmi3GetClock,
    fmi3SetFloat32,
    fmi3SetInt8,
    fmi3SetUInt8,
    fmi3SetInt16,
    fmi3SetUInt16,
    fmi3SetUInt32,
    fmi3SetInt64,
    fmi3SetUInt64,
    fmi3SetBoolean,
    fmi3SetBinary,
    fmi3SetClock,
    fmi3GetNumberOfVariableDependencies,
    fmi3GetVariableDependencies,
    fmi3GetFMUState,
    fmi3SetFMUState,
    fmi3FreeFMUState,
    fmi3SerializedFMUStateSize,
    fmi3SerializeFMUState,
    fmi3DeserializeFMUState,
    fmi3GetDirectionalDerivative,
    fmi3GetAdjointDerivative,
    fmi3EnterConfigurationMode,
    fmi3ExitConfigurationMode,
    fmi3GetIntervalDecimal,
    fmi3GetIntervalFraction,
    fmi3GetShiftDecimal,
    fmi3GetShiftFraction,
    fmi3SetIntervalDecimal,
    fmi3SetIntervalFraction,
    fmi3SetShiftDecimal,
    fmi3SetShiftFraction,
    fmi3EvaluateDiscreteStates,
    fmi3UpdateDiscreteStates,
    fmi3EnterContinuousTimeMode,
    fmi3CompletedIntegratorStep,
    fmi3SetTime,
    fmi3SetContinuousStates,
    fmi3GetContinuousStateDerivatives,
    fmi3GetEventIndicators,
    fmi3GetContinuousStates,
    fmi3GetNominalsOfContinuousStates,
    fmi3GetNumberOfEventIndicators,
    fmi3GetNumberOfContinuousStates,
    fmi3GetOutputDerivatives,
    fmi3ActivateModelPartition,
);
