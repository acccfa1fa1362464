# Work that `workers` spreads (trial simulation, a protocol's detector fits) runs in
# `workers` spawned processes on this machine (one: in the experiment's own process).
name: local
