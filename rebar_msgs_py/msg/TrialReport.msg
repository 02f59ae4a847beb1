# One offline planning trial of experience accumulation (paper section VI).
uint32 index
bool reached_goal
float64 search_time          # s, graph search
float64 to_time_min          # s, over the trial's attempted transitions
float64 to_time_mean         # s
float64 to_time_max          # s
uint32 succeeded             # subproblems solved
uint32 failed
uint32 not_attempted
float64 path_cost            # NaN when the goal was not reached
uint32 lead_length           # transitions in the lead
