# Work that `workers` spreads (trial simulation, a protocol's detector fits) runs as Ray
# tasks: pip install -e ".[cluster]". Results come back to this process, which alone
# writes the trial and fit caches (cache.dir on this machine's disk; the cluster's
# workers never touch it). The same seed gives the same trials and metrics as executor=local.
name: ray
address: null       # null: $RAY_ADDRESS, else a new Ray instance on this machine (loopback) with `workers` CPUs;
                    # auto: the cluster this machine joined with `ray start`; ray://<head>:10001: Ray Client
num_cpus: 1         # CPUs each task reserves (a trial or a fit is one process' work)
runtime_env: null   # Ray's runtime_env for the workers, e.g. {pip: [...], env_vars: {...}}; null: none
