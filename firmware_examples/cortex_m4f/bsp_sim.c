/*
 * bsp_sim.c: the simulated board `ykgen pil` runs (docs/firmware.md, "The simulated boards").
 * Its memory map follows ARM's MPS2 FPGA image for the Cortex-M4 (AN386): code at 0, SRAM at
 * 0x20000000, a CMSDK-style timer at 0x40000000 on IRQ 8, 25 MHz. The converters are a
 * made-up APB block at 0x40020000 whose data registers hold IEEE-754 single volts, so the
 * emulator can hand over the simulated plant's value without a second rounding.
 */
#include "bsp.h"

#define BSP_CLOCK_HZ 25000000u

#define REG32(addr) (*(volatile uint32_t *)(addr))
#define REGF(addr) (*(volatile bsp_sample_t *)(addr))

#define TIMER0_CTRL REG32(0x40000000u)
#define TIMER0_VALUE REG32(0x40000004u)
#define TIMER0_RELOAD REG32(0x40000008u)
#define TIMER0_INTCLEAR REG32(0x4000000Cu)
#define TIMER_CTRL_EN 0x1u
#define TIMER_CTRL_IRQEN 0x8u
#define TIMER0_IRQN 8u

#define CONV_ADC_DATA REGF(0x40020000u)
#define CONV_DAC_DATA REGF(0x40020004u)

#define NVIC_ISER0 REG32(0xE000E100u)

void bsp_init(void)
{
    TIMER0_CTRL = 0u;
    CONV_DAC_DATA = 0;   /* the actuator at rest until the first sample */
}

void bsp_timer_start(uint32_t rate_hz)
{
    /* RELOAD + 1 clock ticks per period, as SysTick counts */
    TIMER0_RELOAD = BSP_CLOCK_HZ / rate_hz - 1u;
    TIMER0_VALUE = BSP_CLOCK_HZ / rate_hz - 1u;
    TIMER0_INTCLEAR = 1u;
    NVIC_ISER0 = 1u << TIMER0_IRQN;
    TIMER0_CTRL = TIMER_CTRL_EN | TIMER_CTRL_IRQEN;
}

void bsp_timer_ack(void)
{
    TIMER0_INTCLEAR = 1u;
    /* the write must reach the timer before the handler returns, or the still-set flag
       re-enters the handler at once */
    __asm__ volatile("dsb" ::: "memory");
}

bsp_sample_t bsp_adc_read(void) { return CONV_ADC_DATA; }

void bsp_dac_write(bsp_sample_t command) { CONV_DAC_DATA = command; }

/* Not inlined: the emulator finds the idle point by this symbol's WFI. */
__attribute__((noinline)) void bsp_wait_for_interrupt(void)
{
    __asm__ volatile("wfi" ::: "memory");
}

void bsp_irq_disable(void) { __asm__ volatile("cpsid i" ::: "memory"); }

void bsp_irq_enable(void) { __asm__ volatile("cpsie i" ::: "memory"); }
