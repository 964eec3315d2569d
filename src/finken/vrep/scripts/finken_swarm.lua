-- finken_swarm.lua: the spec's swarm behaviour as a V-REP 3 Lua module (written for finken).
--
-- The spec's functions under the spec's names, for V-REP 3 child scripts:
--   require "finken_swarm"
--   finken = newFinken{}                  -- the script's own finken (its name suffix)
--   finken = newFinken{suffix = "1"}      -- SimFinken#1, from a scene script
--   finken.actuate()                      -- once per actuation call
--   finken.getConfig(), finken.getDetectedDistances()
--
-- It follows finken's reference, finken/swarm/functions.py (get_errors and the
-- functions it calls), operation for operation, so a finken flying it gets the
-- same commands as the Python SwarmBehaviour, bit for bit, when its sensors are
-- handled from the start (finken run vrep --sensors-at-start): the same sums in the
-- same order, the C library's exp/cos/atan2, and the random position drawn as four
-- math.random(...) calls, one per side in the order front, back, left, right,
-- always all four (a side's step counts only when that side is free).

local DEGREE = math.pi / 180
local RADIAN = 180 / math.pi
local CONE_HALF_ANGLE = 45

local function section(config, name, defaults)
  local values = config[name] or {}
  for key, value in pairs(defaults) do
    if values[key] == nil then values[key] = value end
  end
  config[name] = values
  return values
end

-- The spec's prepareConfig: every key the spec has, its default where missing.
function prepareConfig(config)
  config = config or {}
  section(config, "height", {value = 2.4, stability_range = 0.2})
  local pid = section(config, "pid", {})
  section(pid, "x", {p = 2, i = 0, d = 4})
  section(pid, "y", {p = 2, i = 0, d = 4})
  section(pid, "z", {p = 6, i = 0, d = 8})
  section(config, "pitch", {min = -10, max = 10, default = 0})
  section(config, "roll", {min = -10, max = 10, default = 0})
  section(config, "throttle", {min = 0, max = 100, default = 50})
  section(config, "floor_detection", {difference_range = 0.15})
  section(config, "wall_detection", {difference_range = 0.05, yaw_change_required_interval = 15})
  section(config, "random_position", {update_interval = 20, object_detected_factor = 3, no_object_detected_factor = 6})
  local ar = section(config, "attraction_repulsion", {a = 1, b = 4, c = 1.5})
  ar.wCohesion = ar.wCohesion or ar.w_cohesion or 0.8
  ar.wTarget = ar.wTarget or ar.w_target or 0.2
  return config
end

-- A model object of this finken: "SimFinken_sensor_front" means the script's own
-- finken's sensor (V-REP appends the script's suffix), "...#1" another finken's.
function getObjectHandle(name, suffix)
  if suffix and suffix ~= "" then name = name .. "#" .. suffix end
  return simGetObjectHandle(name)
end

-- pitch, roll, yaw in degrees. They are z-y-x angles; V-REP's Euler angles are
-- x-y-z, and the x-y-z angles of the inverse rotation are the negated z-y-x ones:
-- the orientation of the world (any world-aligned object, the floor) seen from the
-- finken's base is (roll, -pitch, -yaw).
local floor = nil
function getObjectOrientation(base)
  floor = floor or simGetObjectHandle("ResizableFloor_5_25#")
  local angles = simGetObjectOrientation(floor, base)
  return {pitch = -angles[2] * RADIAN, roll = angles[1] * RADIAN, yaw = -angles[3] * RADIAN}
end

function isDistanceToFloor(distance, bottomDistance, angle, config)
  if not distance then return false end
  local cosine = math.cos((CONE_HALF_ANGLE - angle) * DEGREE)
  if cosine <= 0 then return false end
  return math.abs(distance - bottomDistance / cosine) < config.difference_range
end

-- Side effect: counter.value counts consecutive detections.
function areDistancesToWall(middle, left, right, counter, config)
  local wallDetected, yawChangeRequired = false, false
  if middle and left and right then
    local hypotenuse = math.sqrt(left * left + right * right)
    local altitude = 0
    if hypotenuse > 0 then altitude = left * right / hypotenuse end
    if math.abs(middle - altitude) < config.difference_range then
      wallDetected = true
      counter.value = counter.value + 1
      yawChangeRequired = counter.value > config.yaw_change_required_interval
    end
  end
  if not wallDetected or yawChangeRequired then counter.value = 0 end
  return wallDetected, yawChangeRequired
end

function getYawError(left, right)
  return math.atan2(left, right) * RADIAN
end

function getAttractionRepulsionPosition(otherObjectPositions, targetPosition, config)
  local a, b, c = config.a, config.b, config.c
  local sx, sy, sz = 0, 0, 0
  for _, p in ipairs(otherObjectPositions) do
    local x, y, z = p[1], p[2], p[3]
    local factor = a - b * math.exp(-(x * x + y * y + z * z) / c)
    sx, sy, sz = sx + x * factor, sy + y * factor, sz + z * factor
  end
  local target = targetPosition or {0, 0, 0}
  local pull = config.wTarget * a
  local w = config.wCohesion
  return {w * sx + target[1] * pull, w * sy + target[2] * pull, w * sz + target[3] * pull}
end

local SIDES = {"front", "back", "left", "right"}
local OBJECT = {front = {-1, 0, 0}, back = {1, 0, 0}, left = {0, -1, 0}, right = {0, 1, 0}}

-- Side effect: context is updated (counters, kept distances, random position, step).
function getErrors(orientation, sensors, context, config)
  local d = {}
  for _, side in ipairs(SIDES) do
    local _, distance = simReadProximitySensor(sensors[side])
    d[side] = distance
  end
  local _, bottom = simReadProximitySensor(sensors.bottom)
  if not bottom then return {} end

  local angles = {front = -orientation.pitch, back = orientation.pitch, left = -orientation.roll, right = orientation.roll}
  local floor = {}
  for _, side in ipairs(SIDES) do
    floor[side] = isDistanceToFloor(d[side], bottom, angles[side], config.floor_detection)
  end

  local walls, counters = config.wall_detection, context.counters
  local wallFront, yawFront = areDistancesToWall(d.front, d.left, d.right, counters.wallDetectedFront, walls)
  local wallBack, yawBack = areDistancesToWall(d.back, d.left, d.right, counters.wallDetectedBack, walls)
  local wallLeft, yawLeft = areDistancesToWall(d.left, d.front, d.back, counters.wallDetectedLeft, walls)
  local wallRight, yawRight = areDistancesToWall(d.right, d.front, d.back, counters.wallDetectedRight, walls)

  local errors = {}
  if yawFront or yawBack then
    errors.yaw = getYawError(d.left, d.right)
  elseif yawLeft or yawRight then
    errors.yaw = getYawError(d.front, d.back)
  end

  local beside = {
    front = wallLeft or wallRight, back = wallLeft or wallRight,
    left = wallFront or wallBack, right = wallFront or wallBack,
  }
  local objects, kept = {}, {bottom = bottom}
  local anyReading = false
  for _, side in ipairs(SIDES) do
    local distance = d[side]
    if distance then
      anyReading = true
      if not (floor[side] or beside[side]) then
        kept[side] = distance
        local axis = OBJECT[side]
        table.insert(objects, {axis[1] * distance, axis[2] * distance, axis[3] * distance})
      end
    end
  end
  context.detectedDistances = kept

  local z = config.height.value - bottom
  local turning = yawFront or yawBack or yawLeft or yawRight
  local stable = math.abs(z) < config.height.stability_range and not turning
  local random = config.random_position
  if not stable then
    context.randomPosition = {0, 0, 0}
  elseif context.counters.global % random.update_interval == 0 then
    -- one draw per side, always all four: -1 or 0 toward front/left, 0 or 1 toward back/right
    local steps = {front = math.random(-1, 0), back = math.random(0, 1), left = math.random(-1, 0), right = math.random(0, 1)}
    local x, y = 0, 0
    if not kept.front then x = x + steps.front end
    if not kept.back then x = x + steps.back end
    if not kept.left then y = y + steps.left end
    if not kept.right then y = y + steps.right end
    local factor = random.no_object_detected_factor
    if anyReading then factor = random.object_detected_factor end
    context.randomPosition = {x * factor, y * factor, 0}
  end

  local next = getAttractionRepulsionPosition(objects, context.randomPosition, config.attraction_repulsion)
  errors.x, errors.y, errors.z = next[1], next[2], z
  context.counters.global = context.counters.global + 1
  return errors
end

-- The spec's PID: no derivative while the previous error is 0; nil resets it.
function newPIDController(gains)
  local integral, previousError = 0, 0
  local controller = {}
  function controller.adjust(error)
    if error == nil then
      integral, previousError = 0, 0
      return 0
    end
    local timeStep = simGetSimulationTimeStep()
    integral = integral + error * timeStep
    local derivative = 0
    if previousError ~= 0 then derivative = (error - previousError) / timeStep end
    previousError = error
    return gains.p * error + gains.i * integral + gains.d * derivative
  end
  return controller
end

function adjustParameter(parameter, error, pid, limits, script)
  local value = limits.default + pid.adjust(error)
  if value > limits.max then
    value = limits.max
  elseif value < limits.min then
    value = limits.min
  end
  simSetScriptSimulationParameter(script, parameter, value)
  return value
end

function adjustYaw(error, orientation, script)
  if error == nil then return end
  local yaw = orientation.yaw + error
  if yaw > 90 then yaw = yaw - 90 end
  simSetScriptSimulationParameter(script, "yaw", yaw)
end

function newFinken(config)
  config = prepareConfig(config)
  local object = getObjectHandle("SimFinken", config.suffix)
  local base = getObjectHandle("SimFinken_base", config.suffix)
  local script = simGetScriptAssociatedWithObject(object)
  local sensors = {}
  for _, side in ipairs({"front", "back", "left", "right", "bottom"}) do
    sensors[side] = getObjectHandle("SimFinken_sensor_" .. side, config.suffix)
  end
  local context = {
    counters = {
      global = 0,
      wallDetectedFront = {value = 0}, wallDetectedBack = {value = 0},
      wallDetectedLeft = {value = 0}, wallDetectedRight = {value = 0},
    },
    detectedDistances = {},
    randomPosition = {0, 0, 0},
  }
  local pid = {x = newPIDController(config.pid.x), y = newPIDController(config.pid.y), z = newPIDController(config.pid.z)}

  local finken = {}
  function finken.actuate()
    local orientation = getObjectOrientation(base)
    local errors = getErrors(orientation, sensors, context, config)
    adjustParameter("pitch", errors.x, pid.x, config.pitch, script)
    adjustParameter("roll", errors.y, pid.y, config.roll, script)
    adjustParameter("throttle", errors.z, pid.z, config.throttle, script)
    adjustYaw(errors.yaw, orientation, script)
  end
  function finken.getConfig() return config end
  function finken.getDetectedDistances() return context.detectedDistances end
  return finken
end
