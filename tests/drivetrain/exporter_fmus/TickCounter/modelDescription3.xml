<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="TickCounter"
  instantiationToken="{6f0c5a4e-tick-counter-0001}"
  description="Counts time events (hand-written test FMU)" generationTool="hand-written"
  variableNamingConvention="flat">
  <ModelExchange modelIdentifier="TickCounter"/>
  <DefaultExperiment startTime="0" stopTime="0.1"/>
  <ModelVariables>
    <Float64 name="time" valueReference="100" causality="independent" variability="continuous"/>
    <Float64 name="period" valueReference="0" causality="parameter" variability="fixed"
      start="0.01"/>
    <Float64 name="phase" valueReference="1" causality="parameter" variability="fixed"
      start="0.01"/>
    <Int32 name="inc" valueReference="2" causality="input" variability="discrete" start="1"
      min="0" max="1000"/>
    <Boolean name="enable" valueReference="3" causality="input" variability="discrete"
      start="true"/>
    <Int32 name="count" valueReference="4" causality="output" variability="discrete"
      initial="calculated"/>
    <Boolean name="odd" valueReference="5" causality="output" variability="discrete"
      initial="calculated"/>
    <Float64 name="y" valueReference="6" causality="output" variability="continuous"
      initial="calculated"/>
    <Float64 name="der(y)" valueReference="7" causality="local" variability="continuous"
      initial="calculated" derivative="6"/>
    <String name="label" valueReference="8" causality="output" variability="discrete"
      initial="calculated"/>
    <String name="tag" valueReference="9" causality="input" variability="discrete">
      <Start value=""/>
    </String>
  </ModelVariables>
  <ModelStructure>
    <Output valueReference="4" dependencies=""/>
    <Output valueReference="5" dependencies=""/>
    <Output valueReference="6" dependencies=""/>
    <Output valueReference="8" dependencies=""/>
    <ContinuousStateDerivative valueReference="7" dependencies=""/>
    <InitialUnknown valueReference="4" dependencies=""/>
    <InitialUnknown valueReference="5" dependencies=""/>
    <InitialUnknown valueReference="6" dependencies=""/>
    <InitialUnknown valueReference="7" dependencies=""/>
    <InitialUnknown valueReference="8" dependencies=""/>
  </ModelStructure>
</fmiModelDescription>
