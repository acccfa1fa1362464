# Trials from logs recorded on real robots (docs/recorded.md has an example per layout
# and importer). Units are converted to SI; time is seconds from each trial's start.
_target_: plugins.datasets.recorded.Recorded
path: null              # file or folder of recorded trials (required), e.g. dataset.path=/data/my_logs
format: auto            # auto (detect the layout under path, say what was found; ambiguous -> asks) | table | folder | rosbag | rtde | franka | uci
pattern: null           # glob (or list) of trial file / folder names, searched recursively; null: the format's default
manifest: null          # CSV with columns trial, label, onset (s from trial start), split, start, stop (s) and extras for meta; relative to path
label_map: null         # regex -> label (or a list of [regex, label] pairs, for the command line), searched in what label_from names; first match wins
label_from: null        # what label_map searches: path (null: the trial's path relative to path, e.g. failed/run_03.bag; UCI: the class name first) | name (the trial's own name) | folder (the folder holding it) | class (UCI) | k (the k-th path component: 0 topmost, -2 the trial's folder)
default_label: null     # label of trials nothing else labels; null: such trials are skipped and reported
time_column: null       # name (or position, folder layout) of the time column, or [secs, nsecs] (whole seconds and nanoseconds); null: t, time or timestamp, else the first column
time_unit: null         # s | ms | us | ns of time columns and phase files; null: the format's convention (franka ms, others s)
time_format: null       # date-time strings in the time column: ISO8601 or a strftime format, e.g. '%Y-%m-%d %H:%M:%S.%f'; null: numbers
columns: null           # table layout: signal -> list of column names, or one glob over the names ('motor_torque_*': the matches in file order); null: group name[i], name_i, name.i columns by name
trial_column: null      # table layout: the column naming each row's execution (one table, many trials: one trial per id, each on its own time base, named file#id); null: a file is one trial
label_column: null      # table layout: a column constant per trial giving its label (through label_values); a trial where it changes is skipped and reported
label_values: null      # value -> label for label_column, e.g. {false: success, true: failure} (or [[value, label], ...]); null: string values are the labels
kind_column: null       # table layout: a column constant per trial naming the failure kind: a failed trial's label (through kind_values) for identify; its value is kept in meta
kind_values: null       # value -> label for kind_column, e.g. {1: collision, 2: jammed}; null: a string kind is the label, a number <kind_column>_<value>
phase_column: null      # table layout: a per-sample column whose changes of value start the phases (meta.phases, for align=phases)
meta_columns: null      # table layout: list of columns constant per trial kept in meta (e.g. [setting]); a trial where one changes is skipped and reported
files: null             # folder layout: file-name glob -> {signal, columns (positions, 0 = time, or header names), units, optional} or a list of them
phases_file: null       # folder layout: glob of the per-trial file of phase start times (one a line; `t`, `name t` or `t name`) -> meta.phases; a missing, empty or bad one keeps the trial (meta.phases_missing), left out only by a detector that needs phases
units: null             # signal -> unit of the recorded values (mm, deg, Nmm, mA, ... or a factor; a list gives one per component)
topics: null            # rosbag: topic -> signal name (JointState: [q, dq, tau]); null: every WrenchStamped, JointState, PoseStamped topic (the others are listed, with their types, in the summary)
stamp: header           # rosbag: header (message header stamps) | receive (the bag's record times)
period: null            # s; sample period of formats without time stamps; null: UCI's 0.021
rate_tolerance: 0.25    # relative; the 5th-95th percentile of sample intervals must lie within median*(1 +- this), else "a mix of rates"; null: no check
strict: false           # true: any bad file stops the load; false: bad files are skipped and reported
