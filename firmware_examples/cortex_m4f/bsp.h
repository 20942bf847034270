/*
 * bsp.h: the board-support layer the application needs. Replace bsp_sim.c (the simulated
 * board that `ykgen pil` emulates) with an implementation over your HAL; app.c stays as is.
 *
 * The converters exchange volts as float. A real board converts between its ADC/DAC codes
 * and volts here, in the BSP, so the regulator sees the same numbers the design assumed.
 */
#ifndef BSP_H
#define BSP_H

#include <stdint.h>

/* The vector the sampling timer's interrupt lands on (startup.c names every vector). */
#define BSP_SAMPLE_IRQ_HANDLER TIMER0_IRQHandler

void bsp_init(void);                       /* clocks, converters; no interrupt yet */
void bsp_timer_start(uint32_t rate_hz);    /* the sampling timer and its interrupt */
void bsp_timer_ack(void);                  /* clear the timer's interrupt flag */
/* The converters' sample: volts as float, or, for a q31 regulator (the build defines BSP_Q31
   when the generated header is q31), the regulator's measurement and command words
   (docs/fixed-point.md). */
#ifdef BSP_Q31
typedef int32_t bsp_sample_t;
#else
typedef float bsp_sample_t;
#endif
bsp_sample_t bsp_adc_read(void);           /* this sampling instant's measurement */
void bsp_dac_write(bsp_sample_t command);  /* the actuator command */
void bsp_wait_for_interrupt(void);         /* sleep until the next interrupt */
void bsp_irq_disable(void);                /* mask interrupts (telemetry copies) */
void bsp_irq_enable(void);

#endif /* BSP_H */
