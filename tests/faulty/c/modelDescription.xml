<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="AuvsyncTestFaultyC" guid="{6f1e6c1e-0b7a-4f43-9d55-auvsync-faulty-c}"
    description="Test-only FMU that fails on purpose (tests/faulty/c)" generationTool="auvsync tests" variableNamingConvention="flat">
  <CoSimulation modelIdentifier="AuvsyncTestFaultyC" canHandleVariableCommunicationStepSize="true" needsExecutionTool="false"/>
  <DefaultExperiment startTime="0" stopTime="2" stepSize="0.01"/>
  <ModelVariables>
    <ScalarVariable name="fault" valueReference="0" causality="parameter" variability="fixed" initial="exact"
        description="0 none, 1 doStep fmi2Error, 2 doStep fmi2Fatal, 3 getReal fmi2Error, 4 NaN, 5 hang in C"><Integer start="0"/></ScalarVariable>
    <ScalarVariable name="fault_time" valueReference="1" causality="parameter" variability="fixed" initial="exact"
        description="time of the fault"><Real start="1"/></ScalarVariable>
    <ScalarVariable name="y" valueReference="2" causality="output" variability="continuous" initial="calculated"
        description="time at the end of the last step"><Real/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs><Unknown index="3" dependencies=""/></Outputs>
    <InitialUnknowns><Unknown index="3" dependencies=""/></InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
