// The navrun motor controller on an RP2040 board (Raspberry Pi Pico, Arduino-Pico core), using the
// C library of firmware_bridge/firmware/. Wiring and the bench check: ../../README.md.
//
//   UART0 (Serial1)  GP0 TX -> host RX, GP1 RX <- host TX, 115200 8N1, 3.3 V levels
//   PWM  GP2         steering servo, 50 Hz, 1000..2000 us
//   PWM  GP3         drive ESC, 50 Hz, 1000..2000 us (1500 us is stop)
//   GP4, GP5         wheel encoders, one channel each (direction from the commanded speed)
//
// Copy nav_frame.[ch], nav_protocol.[ch] and nav_controller.[ch] into this folder: the Arduino
// build compiles every .c file beside the sketch.

extern "C" {
#include "nav_controller.h"
}
#include "hardware/timer.h"
#include "hardware/watchdog.h"

static const int STEER_PIN = 2;
static const int DRIVE_PIN = 3;
static const int ENCODER_LEFT_PIN = 4;
static const int ENCODER_RIGHT_PIN = 5;

// This platform's mechanical limits: the library checks the protocol's ranges, the firmware clips
// a valid setpoint to what its hardware can do (docs/protocol.md section 6).
static const int32_t STEER_TRAVEL_CDEG = 2500;  // the servo's +-25 degrees
static const int32_t TOP_SPEED_MM_S = 2000;     // what full ESC travel gives
static const int32_t PULSE_CENTRE_US = 1500;
static const int32_t PULSE_SPAN_US = 500;
static const float MM_PER_COUNT = 0.5f;          // wheel circumference / counts per revolution

static struct nav_controller controller;
static struct nav_setpoint applied;  // what the outputs were last set to
static volatile int32_t encoder_counts[2];

static int64_t now_us() {
  return (int64_t)time_us_64();  // 64-bit microseconds since boot: it does not wrap
}

static int32_t clip(int32_t value, int32_t limit) {
  return value > limit ? limit : value < -limit ? -limit : value;
}

static void write_pulse(int pin, int32_t value, int32_t limit) {
  analogWrite(pin, PULSE_CENTRE_US + clip(value, limit) * PULSE_SPAN_US / limit);
}

// Hooks the library calls. They run inside nav_controller_receive and nav_controller_tick.
static void transmit(void *, const uint8_t *bytes, size_t len) {
  Serial1.write(bytes, len);
}

static void set_outputs(void *, const struct nav_setpoint *setpoint) {
  applied = *setpoint;
  write_pulse(STEER_PIN, setpoint->steer_cdeg, STEER_TRAVEL_CDEG);
  write_pulse(DRIVE_PIN, setpoint->speed_mm_s, TOP_SPEED_MM_S);
}

static void read_sensors(void *, struct nav_measured *measured) {
  static int32_t last_counts[2];
  static int64_t last_us;
  int64_t t = now_us();
  int32_t left = encoder_counts[0];
  int32_t right = encoder_counts[1];
  float dt_s = (t - last_us) / 1e6f;

  // The servo has no feedback: the steering reported is the one commanded, clipped.
  measured->steer_cdeg = (int16_t)clip(applied.steer_cdeg, STEER_TRAVEL_CDEG);
  measured->speed_mm_s =
      dt_s > 0 ? (int16_t)(((left - last_counts[0]) + (right - last_counts[1])) * MM_PER_COUNT / 2 / dt_s) : 0;
  measured->lateral_mm_s = 0;
  measured->enc_left = left;
  measured->enc_right = right;
  last_counts[0] = left;
  last_counts[1] = right;
  last_us = t;
}

static void count_left() {
  encoder_counts[0] += applied.speed_mm_s < 0 ? -1 : 1;
}

static void count_right() {
  encoder_counts[1] += applied.speed_mm_s < 0 ? -1 : 1;
}

void setup() {
  // Outputs at stop before anything else: 50 Hz, and a range of 20000 makes one step one microsecond.
  analogWriteFreq(50);
  analogWriteRange(20000);
  analogWrite(STEER_PIN, PULSE_CENTRE_US);
  analogWrite(DRIVE_PIN, PULSE_CENTRE_US);
  pinMode(ENCODER_LEFT_PIN, INPUT_PULLUP);
  pinMode(ENCODER_RIGHT_PIN, INPUT_PULLUP);
  attachInterrupt(digitalPinToInterrupt(ENCODER_LEFT_PIN), count_left, RISING);
  attachInterrupt(digitalPinToInterrupt(ENCODER_RIGHT_PIN), count_right, RISING);
  Serial1.setTX(0);
  Serial1.setRX(1);
  Serial1.begin(115200);

  struct nav_config config = {NAV_PROTOCOL_VERSION, 0};  // 0: this base cannot strafe
  struct nav_hooks hooks = {nullptr, transmit, set_outputs, read_sensors, nullptr};
  nav_controller_init(&controller, &config, &hooks, now_us());
  // If this loop ever hangs, the chip resets within 50 ms; the host sees the reboot in telemetry
  // (uptime falls) and must re-arm.
  watchdog_enable(50, true);
}

void loop() {
  uint8_t byte;
  // Each byte is stamped when it is taken from the UART's buffer: that is when it arrived, to the
  // resolution of this loop, which runs far faster than the 1 ms the library needs.
  while (Serial1.available() > 0) {
    byte = (uint8_t)Serial1.read();
    nav_controller_receive(&controller, &byte, 1, now_us());
  }
  nav_controller_tick(&controller, now_us());
  watchdog_update();
}
