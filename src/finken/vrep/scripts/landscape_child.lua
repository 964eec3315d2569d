-- landscape_child.lua: the report's landscape search (its move()) as a V-REP 3 child script, for every finken.
-- finken run vrep-landscape --script landscape_child.lua (the default). Written for finken, after
-- finken/landscape/behaviour.py (SpecSearch): a random walk over the floor camera's lightness that keeps
-- its direction while the floor gets lighter, flown by PIDs on the target in the finken's own frame.
require "finken_swarm" -- isDistanceToFloor, areDistancesToWall, newPIDController, getObjectOrientation, ...

local SIDES = {"front", "back", "left", "right"}
local AXES = {front = {-1, 0, 0}, back = {1, 0, 0}, left = {0, -1, 0}, right = {0, 1, 0}}
local NEIGHBOURS = {front = {"left", "right"}, back = {"left", "right"}, left = {"front", "back"}, right = {"front", "back"}}
local HEIGHT, TILT, RANDOM_STEP, RANDOM_INTERVAL = 1.5, 10, 2, 5

local function clamp(value, low, high)
  if value > high then return high elseif value < low then return low end
  return value
end

function newSearcher()
  local object = simGetObjectHandle("SimFinken")
  local base = simGetObjectHandle("SimFinken_base")
  local camera = simGetObjectHandle("Floor_camera")
  local script = simGetScriptAssociatedWithObject(object)
  local sensors = {}
  for _, side in ipairs({"front", "back", "left", "right", "bottom"}) do
    sensors[side] = simGetObjectHandle("SimFinken_sensor_" .. side)
  end
  local pidX, pidY = newPIDController{p = 6, i = 0, d = 8}, newPIDController{p = 6, i = 0, d = 8}
  local pidClimb = newPIDController{p = 1, i = 0, d = 1}
  local attraction = {a = 0.4, b = 0.5, c = 4, wCohesion = 1, wTarget = 0}
  local floor, wall = {difference_range = 0.15}, {difference_range = 0.05, yaw_change_required_interval = math.huge}
  local iteration, target, oldGradient, oldDirection = 0, nil, nil, nil

  -- the side readings that are objects: not the floor, not beside a sensor that sees a wall square on
  local function objectsAround(orientation)
    local d = {}
    for _, side in ipairs(SIDES) do
      local _, distance = simReadProximitySensor(sensors[side])
      d[side] = distance
    end
    local _, bottom = simReadProximitySensor(sensors.bottom)
    local tilt = {front = -orientation.pitch, back = orientation.pitch, left = -orientation.roll, right = orientation.roll}
    local seesWall = {}
    for _, side in ipairs(SIDES) do
      local a, b = NEIGHBOURS[side][1], NEIGHBOURS[side][2]
      seesWall[side] = areDistancesToWall(d[side], d[a], d[b], {value = 0}, wall)
    end
    local objects = {}
    for _, side in ipairs(SIDES) do
      local distance = d[side]
      local isFloor = bottom and isDistanceToFloor(distance, bottom, tilt[side], floor)
      local beside = seesWall[NEIGHBOURS[side][1]] or seesWall[NEIGHBOURS[side][2]]
      if distance and not isFloor and not beside then
        local axis = AXES[side]
        table.insert(objects, {axis[1] * distance, axis[2] * distance, 0})
      end
    end
    return objects
  end

  local searcher = {}
  function searcher.move()
    local position = simGetObjectPosition(object, -1)
    local orientation = getObjectOrientation(base)
    local yaw = math.rad(orientation.yaw)
    local c, s = math.cos(yaw), math.sin(yaw)
    target = target or {position[1], position[2]}

    local objects = objectsAround(orientation)
    local _, colours = simReadVisionSensor(camera)
    local gradient = 1 -- no picture yet: black
    if colours then gradient = 1 - colours[1] end
    local detected = #objects > 0
    if oldDirection and oldGradient and gradient - oldGradient < 0 then
      objects, detected = oldDirection, true -- lighter than before: keep the direction
    end
    if not detected and iteration % RANDOM_INTERVAL == 0 then
      local axis = AXES[SIDES[math.random(4)]]
      objects = {{RANDOM_STEP * axis[1], RANDOM_STEP * axis[2], 0}}
    end
    if #objects > 0 then
      local offset = getAttractionRepulsionPosition(objects, nil, attraction)
      target = {position[1] + c * offset[1] - s * offset[2], position[2] + s * offset[1] + c * offset[2]}
      oldDirection = objects
    end
    oldGradient = gradient
    iteration = iteration + 1

    -- fly there: the target in the finken's frame gives pitch (x) and roll (y); the climb rate the throttle
    local ex, ey = target[1] - position[1], target[2] - position[2]
    local pitch = clamp(pidX.adjust(c * ex + s * ey), -TILT, TILT)
    local roll = clamp(pidY.adjust(-s * ex + c * ey), -TILT, TILT)
    local velocity = simGetVelocity(object)
    local throttle = clamp(50 + pidClimb.adjust((HEIGHT - position[3]) - velocity[3]), 0, 100)
    simSetScriptSimulationParameter(script, "pitch", pitch)
    simSetScriptSimulationParameter(script, "roll", roll)
    simSetScriptSimulationParameter(script, "throttle", throttle)
  end
  return searcher
end

if (sim_call_type == sim_childscriptcall_initialization) then
  searcher = newSearcher()
end

if (sim_call_type == sim_childscriptcall_actuation) then
  searcher.move()
end
