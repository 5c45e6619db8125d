"""The analysis layer: the algorithms the stages run (branch switching at Hopf points, section
labels, windows), below the stages and above the model and numerics. No stage module is
imported here."""
