# The slow tests: Monte Carlo checks of the statistics and long convergence runs, labelled
# `slow` beside their folder (`ctest -LE slow` leaves them out). CTest reads this file after
# the discovered tests, so every name here must exist (a stale name is an error).
foreach(name
    Analytic.FormulaAgreesWithMonteCarlo
    PhaseScreen.StructureFunctionMatchesVonKarmanWithSubharmonics
    Reconstructor.WarmStartReachesTheToleranceInFewerIterations
    Simulate.AWrongWindModelLowersTheMultiStrehlOnly
    Simulate.TheMultiTimeStepGainsWithTheTrueWindsAndLosesWithReversedOnes
    EstimateWinds.FindsEachLayersWindFromTheReconstructedLayers)
  set_tests_properties(${name} PROPERTIES LABELS slow)  # CTest adds it to the folder's label
endforeach()
