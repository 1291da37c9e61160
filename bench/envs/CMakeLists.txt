# envs_fidelity_report: the ODE ports of cheetah_run and walker_walk against DeepMind Control in MuJoCo, for
# the figures whose reference (envs_reference.md, DMC's own seeds) our seeds cannot reproduce within the
# issue's tolerance by sampling alone. Not a test: it prints ours, the reference and the gap.
add_executable(envs_fidelity_report fidelity_report.cpp)
target_link_libraries(envs_fidelity_report PRIVATE dn_envs)
