-- navrun's guard, an ArduPilot Rover script: stops the vehicle when navrun's GUIDED targets run out.
--
-- In GUIDED, Rover keeps driving on the last target for 3 s when the stream stops. navrun's own
-- protocol stops a robot within its command's time to live, and this script does the same on the
-- autopilot: each SET_POSITION_TARGET_LOCAL_NED navrun sends carries, in time_boot_ms, the moment it
-- expires on this autopilot's clock (navrun estimates the clock with TIMESYNC). Once the newest target
-- has expired, or NAVR_MAX_MS after it arrived if that is sooner (a target with no expiry, or a clock
-- estimate gone wrong), the script switches the vehicle to LOITER, which brakes with the speed
-- controller, or to HOLD where LOITER is refused. It never re-arms nor leaves the stop mode: navrun
-- does that, through GUIDED, by its supervisor's rules.
--
-- Install: copy to the autopilot's APM/scripts/ (SITL: scripts/ in its working folder), set
-- SCR_ENABLE 1, reboot, and set NAVR_SYSID to navrun's system id (docs/mavlink.md).

local PARAM_TABLE_KEY = 86 -- unique among the scripts on one autopilot
local PARAM_PREFIX = "NAVR_"
assert(param:add_table(PARAM_TABLE_KEY, PARAM_PREFIX, 2), "navrun guard: cannot add the NAVR_ parameters")
assert(param:add_param(PARAM_TABLE_KEY, 1, "SYSID", 245), "navrun guard: cannot add NAVR_SYSID")
assert(param:add_param(PARAM_TABLE_KEY, 2, "MAX_MS", 300), "navrun guard: cannot add NAVR_MAX_MS")
local NAVRUN_SYSID = Parameter(PARAM_PREFIX .. "SYSID")
local MAX_MS = Parameter(PARAM_PREFIX .. "MAX_MS")

local SET_POSITION_TARGET_LOCAL_NED = 84
local MODE_HOLD, MODE_LOITER, MODE_GUIDED = 4, 5, 15
local SEVERITY_ERROR, SEVERITY_WARNING, SEVERITY_INFO = 3, 4, 6
local PERIOD_MS = 10 -- how often it runs: the stop lands at most this late
local REPORT_MS = 1000

-- The queue holds what arrives between two runs: at 100 Hz and 10 ms, one or two targets.
mavlink:init(8, 1)
mavlink:register_rx_msgid(SET_POSITION_TARGET_LOCAL_NED)

-- Times are ArduPilot's uint32_t milliseconds, and every comparison is of a difference of two of
-- them, which wraps as the clock does (after 49 days), instead of Lua's integers, 32-bit here.
local arrived = nil -- when navrun's newest target arrived; nil: none since GUIDED was entered
local life_ms = 0 -- how long after its arrival it expires
local last_mode = -1
local trips = 0
local last_report = millis()

-- A received message is ArduPilot's mavlink_message_t from its checksum on: checksum (2 bytes),
-- magic, len, incompat and compat flags, seq, sysid, compid, msgid (3 bytes), then the payload.
-- Returns the target's life from its arrival, or nil for a message that is not navrun's.
local function target_life_ms(msg, at)
  if string.byte(msg, 8) ~= NAVRUN_SYSID:get() then
    return nil
  end
  local expiry = uint32_t((string.unpack("<I4", msg, 13)))
  local most_ms = MAX_MS:get()
  if expiry == uint32_t(0) then
    return most_ms
  end
  local life = (expiry - at):toint() -- negative, on 32-bit integers, for an expiry already past
  if life < 0 then
    return 0
  end
  return math.min(life, most_ms)
end

local function stop(silent_ms)
  trips = trips + 1
  -- Said before the mode changes: a named value goes out at once, a HEARTBEAT on its schedule, so
  -- navrun learns the stop is the guard's before it sees the mode, and does not take it for a
  -- person's or a ground station's.
  gcs:send_named_float("NAVR_TRIPS", trips)
  -- silent_ms, the time since navrun's last target arrived, is the stop's latency on the vehicle.
  if vehicle:set_mode(MODE_LOITER) then
    gcs:send_text(SEVERITY_WARNING, string.format("navrun guard: no target for %d ms, LOITER", silent_ms))
  elseif vehicle:set_mode(MODE_HOLD) then
    gcs:send_text(SEVERITY_WARNING, string.format("navrun guard: no target for %d ms, HOLD", silent_ms))
  else
    gcs:send_text(SEVERITY_WARNING, "navrun guard: targets expired, and LOITER and HOLD both refused")
  end
  arrived = nil
end

local function update()
  local now = millis()
  while true do
    local msg, _, at = mavlink:receive_chan()
    if not msg then
      break
    end
    local life = target_life_ms(msg, at)
    if life then
      arrived, life_ms = at, life
    end
  end
  local mode = vehicle:get_mode()
  if mode ~= last_mode then
    -- A target from before GUIDED was entered (again) is not one to stop on: navrun has re-armed.
    if mode == MODE_GUIDED then
      arrived = nil
    end
    last_mode = mode
  end
  if arrived and mode == MODE_GUIDED and arming:is_armed() then
    local silent_ms = (now - arrived):toint()
    if silent_ms >= life_ms then
      stop(silent_ms)
    end
  end
  if (now - last_report):toint() >= REPORT_MS then
    -- navrun reads this to know the guard runs, and which of its stops were the guard's: it does
    -- not arm a vehicle whose guard is silent.
    gcs:send_named_float("NAVR_TRIPS", trips)
    last_report = now
  end
end

-- An error in one run must not end the guard: it is said, and the next run tries again.
local function protected()
  local ok, err = pcall(update)
  if not ok then
    gcs:send_text(SEVERITY_ERROR, "navrun guard: " .. tostring(err))
  end
  return protected, PERIOD_MS
end

gcs:send_text(SEVERITY_INFO, "navrun guard: running")
return protected()
