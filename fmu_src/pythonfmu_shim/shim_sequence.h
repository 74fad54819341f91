/* The FMI 2.0 Co-Simulation call sequence of the status shim (status_shim.c): its states and,
 * for every function it checks, the states the function is allowed in.
 *
 * These are the framework's (fmu_src/framework: the states of fmu_instance.h, the sets of
 * fmu_calls.h and each fmu_allowed call of fmu_fmi2.c, fmu_state.c, fmu_jacobian.c) without
 * the framework's error state and Model Exchange states, which the shim does not have. They
 * are not trusted to stay so: before the shim is compiled, gearfmu.build.pythonfmu reads every
 * ALLOWED_<function> below and the framework's set of that function, and compiles a check
 * that fails, naming the function, unless the two are equal value by value (and fails if the
 * framework checks an fmi2 function this file does not list). */
#ifndef SHIM_SEQUENCE_H
#define SHIM_SEQUENCE_H

enum {
    INSTANTIATED = 1 << 0,
    INIT_MODE = 1 << 1,
    STEP_COMPLETE = 1 << 2,
    STEP_FAILED = 1 << 3,
    TERMINATED = 1 << 4,
    FATAL = 1 << 5 /* the inner library returned fmi2Fatal: only fmi2FreeInstance remains */
};
#define ALL_STATES (INSTANTIATED | INIT_MODE | STEP_COMPLETE | STEP_FAILED | TERMINATED)
#define GETTER_STATES (INIT_MODE | STEP_COMPLETE | STEP_FAILED | TERMINATED)
#define SETTER_STATES (INSTANTIATED | INIT_MODE | STEP_COMPLETE)
#define STATUS_STATES (STEP_COMPLETE | STEP_FAILED | TERMINATED)

#define ALLOWED_fmi2SetDebugLogging ALL_STATES
#define ALLOWED_fmi2SetupExperiment INSTANTIATED
#define ALLOWED_fmi2EnterInitializationMode INSTANTIATED
#define ALLOWED_fmi2ExitInitializationMode INIT_MODE
#define ALLOWED_fmi2Terminate (STEP_COMPLETE | STEP_FAILED)
#define ALLOWED_fmi2Reset ALL_STATES
#define ALLOWED_fmi2GetReal GETTER_STATES
#define ALLOWED_fmi2GetInteger GETTER_STATES
#define ALLOWED_fmi2GetBoolean GETTER_STATES
#define ALLOWED_fmi2GetString GETTER_STATES
#define ALLOWED_fmi2SetReal SETTER_STATES
#define ALLOWED_fmi2SetInteger SETTER_STATES
#define ALLOWED_fmi2SetBoolean SETTER_STATES
#define ALLOWED_fmi2SetString SETTER_STATES
#define ALLOWED_fmi2GetFMUstate ALL_STATES
#define ALLOWED_fmi2SetFMUstate ALL_STATES
#define ALLOWED_fmi2FreeFMUstate ALL_STATES
#define ALLOWED_fmi2SerializedFMUstateSize ALL_STATES
#define ALLOWED_fmi2SerializeFMUstate ALL_STATES
#define ALLOWED_fmi2DeSerializeFMUstate ALL_STATES
#define ALLOWED_fmi2DoStep STEP_COMPLETE
#define ALLOWED_fmi2GetStatus STATUS_STATES
#define ALLOWED_fmi2GetRealStatus STATUS_STATES
#define ALLOWED_fmi2GetIntegerStatus STATUS_STATES
#define ALLOWED_fmi2GetBooleanStatus STATUS_STATES
#define ALLOWED_fmi2GetStringStatus STATUS_STATES

/* The optional functions a pythonfmu slave does not provide: forwarded in every state, the
 * inner library refuses them (the framework computes directional derivatives, the shim's
 * FMU declares none). */
#define FORWARDED_fmi2GetDirectionalDerivative ALL_STATES
#define FORWARDED_fmi2SetRealInputDerivatives ALL_STATES
#define FORWARDED_fmi2GetRealOutputDerivatives ALL_STATES

#endif /* SHIM_SEQUENCE_H */
