<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="Stopper"
  guid="{7a1d3c2e-stopper-0001}" description="Asks to end the simulation at stop_time (hand-written test FMU)"
  generationTool="hand-written" variableNamingConvention="flat" numberOfEventIndicators="0">
  <ModelExchange modelIdentifier="Stopper" canGetAndSetFMUstate="true"/>
  <CoSimulation modelIdentifier="Stopper" canGetAndSetFMUstate="true"
    canHandleVariableCommunicationStepSize="true"/>
  <UnitDefinitions>
    <Unit name="s"><BaseUnit s="1"/></Unit>
  </UnitDefinitions>
  <DefaultExperiment startTime="0" stopTime="0.1"/>
  <ModelVariables>
    <ScalarVariable name="stop_time" valueReference="0" causality="parameter" variability="fixed">
      <Real start="0.05" unit="s"/>
    </ScalarVariable>
    <ScalarVariable name="rate" valueReference="1" causality="parameter" variability="fixed">
      <Real start="1"/>
    </ScalarVariable>
    <ScalarVariable name="y" valueReference="2" causality="output" variability="continuous"
      initial="exact">
      <Real start="0"/>
    </ScalarVariable>
    <ScalarVariable name="der(y)" valueReference="3" causality="local"
      variability="continuous" initial="calculated">
      <Real derivative="3"/>
    </ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="3"/>
    </Outputs>
    <Derivatives>
      <Unknown index="4" dependencies=""/>
    </Derivatives>
    <InitialUnknowns>
      <Unknown index="4" dependencies=""/>
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
