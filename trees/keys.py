"""Blackboard keys of a task run (absolute names). Behaviours declare which of these they read and write."""

REQUEST = "/request"            # RunRequest: task, object, seed, judge parts
PREFLIGHT = "/preflight"        # dict: what was checked
FIRST_FRAME = "/first_frame"    # RGBDFrame of the discovery view
DISCOVERY = "/discovery"        # perception.discovery.Discovery (validated; fallback_used / reason set by the tree)
DISCOVERY_FAILURES = "/discovery_failures"  # list[str]: why each discovery attempt failed
PARTS = "/parts"                # list[str]: the segmenter's vocabulary
RESOLUTION = "/resolution"      # perception.resolver.Resolution
TARGETS = "/targets"            # list[str]: part names the task needs
SCANS = "/scans"                # list[dict]: one record per scan / rescan (views, frames, durations, target)
MAP = "/map"                    # mapping.io.MapData (latest export)
MAP_VERSION = "/map_version"    # int: bumped at every export
MAPPER_STATUS = "/mapper_status"  # dict: the mapper service's last status
COVERAGE = "/coverage"          # dict part -> labelled points
WEAK_PART = "/weak_part"        # str | None: the target part with the least coverage
PROPOSAL = "/proposal"          # runtime.grasping.Proposal of the current grasp round
GRASP_ROUND = "/grasp_round"    # int: 1, then 2 after the rescan
CURSOR = "/candidate_cursor"    # int: next rank to try in the current round
EXHAUSTED = "/candidates_exhausted"  # bool: the current round has nothing left to try
CANDIDATE = "/candidate"        # runtime.grasping.Attempt being tried
MOTION = "/motion"              # motion.grasp_motion.GraspMotion of the candidate
EXECUTION = "/execution"        # motion.execution.ExecutionResult of the candidate
ATTEMPTS = "/attempts"          # list[runtime.grasping.Attempt]: every candidate tried, in order
OUTCOME = "/outcome"            # Attempt that lifted (with its verification)
RESULT = "/result"              # dict: result.json contents, assembled by the report behaviour

ALL = (REQUEST, PREFLIGHT, FIRST_FRAME, DISCOVERY, DISCOVERY_FAILURES, PARTS, RESOLUTION, TARGETS, SCANS, MAP,
       MAP_VERSION, MAPPER_STATUS, COVERAGE, WEAK_PART, PROPOSAL, GRASP_ROUND, CURSOR, EXHAUSTED, CANDIDATE, MOTION,
       EXECUTION, ATTEMPTS, OUTCOME, RESULT)
