/* A port skeleton: the HAL (pso_hal.h) for a Cortex-M7 board such as an STM32F7 at 216 MHz.
 *
 * Every function below is what a real port writes; the comments say with what. Nothing here
 * is vendor code: the register-level details are the port's (CMSIS and the vendor's HAL or
 * LL drivers are fine, the core needs none of them). Build it with the core:
 *
 *   arm-none-eabi-gcc -std=c99 -O2 -ffp-contract=off -mthumb -mcpu=cortex-m7 \
 *     -mfpu=fpv5-d16 -mfloat-abi=hard -I.. main.c hal_skeleton.c ../../pso_app.c \
 *     ../../pso_link.c ../../pso_fw.c <startup and linker script of the board>
 *
 * (-ffp-contract=off: the host's bits; a Cortex-M4F has single-precision hardware only,
 * build it -mfloat-abi=soft or softfp: doubles in software, the same bits, see docs.)
 *
 * main.c:
 *     #include "pso_app.h"
 *     static pso_link link;                 (about 35 kB of .bss with the default trace)
 *     int main(void) {
 *       pso_fw_config config = { ... };     (from native_control.configuration() on the
 *                                            host for your plant: period, supply, gains,
 *                                            a_velocity = 1 - exp(-2 pi 100 Hz h), gear,
 *                                            the cycle; or CONFIGURE over the link)
 *       pso_app_run(&link, &config, "my gripper, 15 kg load cell");
 *     }
 */
#include <math.h>
#include <stdint.h>

#include "pso_hal.h"

#define CONTROL_HZ 1000u
#define ENCODER_COUNTS_PER_REV 4096.0 /* quadrature counts per motor revolution (x4) */
#define LOAD_CELL_N_PER_COUNT 0.0     /* calibration: N per ADC count (set from a rig log) */
#define LOAD_CELL_OFFSET_COUNTS 0.0   /* ADC counts at no load (tare at boot) */
#define SUPPLY_V 24.0                 /* the H-bridge's supply, = pso_fw_config.supply */

static volatile uint32_t tick_count;  /* written by the timer interrupt */
static uint32_t served;               /* the last tick the loop ran */
static int32_t encoder_high;          /* the encoder counter's overflows (extension) */
static uint16_t encoder_last;

/* Timer update interrupt at CONTROL_HZ: count, and trigger the ADC's conversion so that
 * the load cell's sample is the tick's (TIMx TRGO -> ADC external trigger in hardware is
 * better still: no interrupt latency in the sampling instant). */
void TIMx_IRQHandler(void) {
  /* clear the update flag */
  tick_count++;
}

void pso_hal_init(void) {
  /* clocks to 216 MHz; the FPU on (SCB->CPACR |= 0xF << 20; dsb; isb) before any double;
   * TIMx at CONTROL_HZ with its update interrupt (lowest latency priority);
   * ADC: the load-cell amplifier's channel, triggered by TIMx, 12-16 bit, with an
   *   anti-aliasing RC below 500 Hz in front (the controller samples at 1 kHz);
   * TIMy in encoder mode (both edges of A and B: x4), 16-bit counter;
   * TIMz PWM at 20 kHz or more on the H-bridge's inputs, complementary with dead time if
   *   the bridge wants it, the enable pin low until the first pso_hal_drive;
   * the UART at 115200 8N1 (or USB CDC), its receive into a ring by interrupt or DMA;
   * tare the load cell (average 256 conversions at rest, no contact). */
  served = 0;
  encoder_high = 0;
  encoder_last = 0;
}

uint32_t pso_hal_wait_tick(void) {
  /* Sleep until the timer's interrupt (__WFI), then return the index of the tick to run.
   * If the loop overran (tick_count moved by more than 1), the index jumps: the core counts
   * it (pso_fw_state.missed_ticks) and the controller still runs on h. */
  while (tick_count == served) {
    /* __WFI(); */
  }
  served = tick_count;
  return served - 1u;
}

double pso_hal_force(void) {
  /* The conversion the timer triggered: wait for its end-of-conversion flag (a few us).
   * Return NAN if it timed out or read a rail (an open bridge, a broken wire): the core
   * latches it and cuts the drive. */
  const int32_t counts = 0; /* ADC data register */
  if (counts <= 0 || counts >= 4095) {
    return NAN;
  }
  return ((double)counts - LOAD_CELL_OFFSET_COUNTS) * LOAD_CELL_N_PER_COUNT;
}

double pso_hal_angle(void) {
  /* Extend the 16-bit counter: the change since the last tick, as a signed 16-bit number,
   * is exact while the motor turns less than half the counter's range per tick. */
  const uint16_t now = 0; /* TIMy->CNT */
  encoder_high += (int16_t)(uint16_t)(now - encoder_last);
  encoder_last = now;
  return (double)encoder_high * (2.0 * 3.14159265358979323846 / ENCODER_COUNTS_PER_REV);
}

void pso_hal_drive(double voltage) {
  /* duty = |V| / supply on the bridge's PWM, direction from the sign; 0 V: both low sides
   * on (brake) or the enable low (coast): the lead screw self-locks or back-drives either
   * way (docs/physics.md, "Realism"). */
  const double duty = fabs(voltage) / SUPPLY_V;
  (void)duty; /* TIMz->CCR1 = (uint32_t)(duty * TIMz->ARR + 0.5); direction pin = V < 0 */
}

int pso_hal_link_read(void) {
  /* One byte from the UART's receive ring, or -1 when it is empty. */
  return -1;
}

void pso_hal_link_write(const uint8_t* data, uint32_t n) {
  /* Into the UART's transmit ring (sent by interrupt or DMA). Drop what does not fit: the
   * protocol's retries recover a reply; STATUS and TELEMETRY are lossy by design. At 115200
   * baud a 1 ms tick carries 11 bytes: a 70-byte STATUS every 50 ticks fits, TELEMETRY
   * (31 bytes a frame) needs decimation >= 3, or USB CDC. */
  (void)data;
  (void)n;
}

double pso_hal_time(void) { return (double)served / (double)CONTROL_HZ; }
