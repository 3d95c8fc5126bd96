# The default mission of `quad fly`: every option left out of the command line comes from here.
# From the south-west of the default city to the north-east; the 12 buildings nearest the
# planar route (flight altitude 5 m) and the 12 taller than 30 m nearest the 3D route are
# missing from the planner's map and are found by the lidar in flight, so both grid2d and
# grid3d replan; the 3D route climbs over the shorter buildings on its way.
world: default_city
start: [-160.5, -240.5, 0.0]      # E, N, U [m; map]: on the ground
goal: [159.5, 79.5, 0.0]          # E, N, U [m; map]: the landing point
hidden_ids: [383, 827, 829, 831, 382, 415, 1201, 1606, 381, 395, 871, 1609,
             1574, 1575, 1576, 403, 834, 1188, 1610, 400, 1607, 1579, 404, 1186]
planner: dstar_lite               # dstar_lite or astar
mode: grid2d                      # grid2d, grid3d or prm
resolution_m: 1.0                 # grid2d cell size [m]; grid3d uses resolution_3d_m
resolution_3d_m: 2.0              # grid3d voxel size [m]
seed: 1                           # sensor noise and wind of the simulator, roadmap sampling
timeout_s: 1800.0                 # wall time before the flight is stopped [s]
