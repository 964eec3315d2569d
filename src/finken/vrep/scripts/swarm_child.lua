-- swarm_child.lua: a V-REP 3 child script for every finken: the spec's swarm behaviour.
-- finken run vrep --script swarm_child.lua (the default) attaches it to each SimFinken;
-- the script's name suffix makes newFinken{} its own finken.
require "finken_swarm"

if (sim_call_type == sim_childscriptcall_initialization) then
	finken = newFinken{}
end

if (sim_call_type == sim_childscriptcall_actuation) then
	finken.actuate()
end

if (sim_call_type == sim_childscriptcall_sensing) then
end

if (sim_call_type == sim_childscriptcall_cleanup) then
end
