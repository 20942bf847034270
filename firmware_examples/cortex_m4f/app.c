/*
 * app.c: the application: one regulator, driven by the sampling timer's interrupt, and a
 * main loop that takes telemetry snapshots. The same file runs on the RISC-V soft-core
 * example; only bsp_sim.c and the startup differ.
 *
 * The build names the generated regulator: -DYK_NAME=strut -DYK_UNAME=STRUT
 * -DYK_HEADER='"strut.h"' (the Makefile derives them from GEN). In your own firmware,
 * write strut_output() and so on directly instead of the YK() macro.
 */
#include <stdint.h>

#include "bsp.h"
#include YK_HEADER

#define YK_JOIN_(a, b) a##_##b
#define YK_JOIN(a, b) YK_JOIN_(a, b)
#define YK(x) YK_JOIN(YK_NAME, x)        /* YK(update) -> strut_update */
#define YK_M(x) YK_JOIN(YK_UNAME, x)     /* YK_M(NQ) -> STRUT_NQ */

/* The converters and the regulator must agree on the sample: volts or q31 words. */
#if defined(YKGEN_Q31) != defined(BSP_Q31)
#error "a q31 regulator needs the BSP built with -DBSP_Q31 (and a float one without it)"
#endif

/* A snapshot for a debugger or a telemetry link, taken at TELEMETRY_HZ in the main loop. */
#define TELEMETRY_HZ 10u

typedef struct {
    uint32_t sample;                 /* interrupts served when the snapshot was taken */
    uint32_t status;                 /* YK_M(STATUS_*) bits seen since the last snapshot */
    uint32_t n_invalid, n_saturated, n_resets;
    YK(real_t) theta[YK_M(NQ)];
} app_telemetry_t;

/* Not static, so that a debugger (and the emulator) find them by name. */
YK(t) app_regulator;
volatile uint32_t app_samples;
volatile app_telemetry_t app_telemetry;

void BSP_SAMPLE_IRQ_HANDLER(void)
{
    /* The command was prepared at the end of the previous interrupt: writing it first puts
       it on the actuator at the sampling instant, with the same latency every sample,
       whatever the update below costs. */
    bsp_dac_write(YK(output)(&app_regulator));
    bsp_timer_ack();
    YK(update)(&app_regulator, bsp_adc_read());
    app_samples = app_samples + 1u;
}

static void take_snapshot(void)
{
    /* Masked, so that theta and the status word come from the same sample. */
    bsp_irq_disable();
    const YK(real_t) *theta = YK(theta)(&app_regulator);
    for (unsigned i = 0; i < YK_M(NQ); i++) {
        app_telemetry.theta[i] = theta[i];
    }
    uint32_t st = YK(status)(&app_regulator);
    YK(clear_status)(&app_regulator, st);   /* sticky bits: report each event once */
    app_telemetry.status = st;
    app_telemetry.n_invalid = app_regulator.n_invalid;
    app_telemetry.n_saturated = app_regulator.n_saturated;
    app_telemetry.n_resets = app_regulator.n_resets;
    app_telemetry.sample = app_samples;
    bsp_irq_enable();
}

int main(void)
{
    bsp_init();
    YK(init)(&app_regulator);   /* before the first interrupt can use it */
    bsp_timer_start(YK_M(SAMPLE_RATE_HZ));

    const uint32_t every = YK_M(SAMPLE_RATE_HZ) / TELEMETRY_HZ;
    uint32_t last = 0u;
    for (;;) {
        bsp_wait_for_interrupt();
        if (app_samples - last >= every) {
            last = app_samples;
            take_snapshot();
        }
    }
}
