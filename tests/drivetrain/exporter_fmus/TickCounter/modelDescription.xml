<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="TickCounter"
  guid="{6f0c5a4e-tick-counter-0001}" description="Counts time events (hand-written test FMU)"
  generationTool="hand-written" variableNamingConvention="flat" numberOfEventIndicators="0">
  <ModelExchange modelIdentifier="TickCounter"/>
  <UnitDefinitions>
    <Unit name="s"/>
  </UnitDefinitions>
  <DefaultExperiment startTime="0" stopTime="0.1"/>
  <ModelVariables>
    <ScalarVariable name="period" valueReference="0" causality="parameter" variability="fixed">
      <Real start="0.01" unit="s"/>
    </ScalarVariable>
    <ScalarVariable name="phase" valueReference="1" causality="parameter" variability="fixed">
      <Real start="0.01" unit="s"/>
    </ScalarVariable>
    <ScalarVariable name="inc" valueReference="2" causality="input" variability="discrete">
      <Integer start="1" min="0" max="1000"/>
    </ScalarVariable>
    <ScalarVariable name="enable" valueReference="3" causality="input" variability="discrete">
      <Boolean start="true"/>
    </ScalarVariable>
    <ScalarVariable name="count" valueReference="4" causality="output" variability="discrete"
      initial="calculated">
      <Integer/>
    </ScalarVariable>
    <ScalarVariable name="odd" valueReference="5" causality="output" variability="discrete"
      initial="calculated">
      <Boolean/>
    </ScalarVariable>
    <ScalarVariable name="y" valueReference="6" causality="output" variability="continuous"
      initial="calculated">
      <Real unit="s"/>
    </ScalarVariable>
    <ScalarVariable name="der(y)" valueReference="7" causality="local"
      variability="continuous" initial="calculated">
      <Real derivative="7"/>
    </ScalarVariable>
    <ScalarVariable name="label" valueReference="8" causality="output" variability="discrete"
      initial="calculated">
      <String/>
    </ScalarVariable>
    <ScalarVariable name="tag" valueReference="9" causality="input" variability="discrete">
      <String start=""/>
    </ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="5" dependencies=""/>
      <Unknown index="6" dependencies=""/>
      <Unknown index="7" dependencies=""/>
      <Unknown index="9" dependencies=""/>
    </Outputs>
    <Derivatives>
      <Unknown index="8" dependencies=""/>
    </Derivatives>
    <InitialUnknowns>
      <Unknown index="5" dependencies=""/>
      <Unknown index="6" dependencies=""/>
      <Unknown index="7" dependencies=""/>
      <Unknown index="8" dependencies=""/>
      <Unknown index="9" dependencies=""/>
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
