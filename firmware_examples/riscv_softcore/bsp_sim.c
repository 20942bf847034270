/*
 * bsp_sim.c: the simulated SoC `ykgen pil` runs (docs/firmware.md, "The simulated boards"),
 * mapped as a NEORV32 would be: instruction memory at 0, data memory at 0x80000000, the
 * CLINT at 0xFFF40000 (mtimecmp at +0x4000, mtime at +0xBFF8, counting the 100 MHz core
 * clock), and the converters as a device on the external bus at 0xF0000000 whose data
 * registers hold IEEE-754 single volts, so the emulator can hand over the simulated plant's
 * value without a second rounding.
 */
#include "bsp.h"

#define BSP_CLOCK_HZ 100000000u

#define REG32(addr) (*(volatile uint32_t *)(addr))
#define REGF(addr) (*(volatile bsp_sample_t *)(addr))

#define CLINT_MTIMECMP_LO REG32(0xFFF44000u)
#define CLINT_MTIMECMP_HI REG32(0xFFF44004u)
#define CLINT_MTIME_LO REG32(0xFFF4BFF8u)
#define CLINT_MTIME_HI REG32(0xFFF4BFFCu)

#define CONV_ADC_DATA REGF(0xF0000000u)
#define CONV_DAC_DATA REGF(0xF0000004u)

#define MIE_MTIE (1u << 7)
#define MSTATUS_MIE (1u << 3)
#define MCAUSE_MACHINE_TIMER 0x80000007u

static uint32_t period_ticks;
static uint64_t next_deadline;

static void set_mtimecmp(uint64_t t)
{
    /* The RISC-V privileged spec's sequence for a 32-bit hart: no intermediate value may be
       below mtime, or the interrupt fires early. */
    CLINT_MTIMECMP_HI = 0xFFFFFFFFu;
    CLINT_MTIMECMP_LO = (uint32_t)t;
    CLINT_MTIMECMP_HI = (uint32_t)(t >> 32);
}

static uint64_t read_mtime(void)
{
    uint32_t hi, lo;
    do {   /* the low word may carry into the high word between the reads */
        hi = CLINT_MTIME_HI;
        lo = CLINT_MTIME_LO;
    } while (hi != CLINT_MTIME_HI);
    return ((uint64_t)hi << 32) | lo;
}

void bsp_init(void)
{
    CONV_DAC_DATA = 0;   /* the actuator at rest until the first sample */
}

void bsp_timer_start(uint32_t rate_hz)
{
    period_ticks = BSP_CLOCK_HZ / rate_hz;
    next_deadline = read_mtime() + period_ticks;
    set_mtimecmp(next_deadline);
    __asm__ volatile("csrs mie, %0" ::"r"(MIE_MTIE));
    __asm__ volatile("csrs mstatus, %0" ::"r"(MSTATUS_MIE));
}

void bsp_timer_ack(void)
{
    /* from the last deadline, not from mtime: the sampling instants do not drift with the
       interrupt's latency */
    next_deadline += period_ticks;
    set_mtimecmp(next_deadline);
}

bsp_sample_t bsp_adc_read(void) { return CONV_ADC_DATA; }

void bsp_dac_write(bsp_sample_t command) { CONV_DAC_DATA = command; }

/* Not inlined: the emulator finds the idle point by this symbol's WFI. */
__attribute__((noinline)) void bsp_wait_for_interrupt(void)
{
    __asm__ volatile("wfi" ::: "memory");
}

void bsp_irq_disable(void) { __asm__ volatile("csrc mstatus, %0" ::"r"(MSTATUS_MIE) : "memory"); }

void bsp_irq_enable(void) { __asm__ volatile("csrs mstatus, %0" ::"r"(MSTATUS_MIE) : "memory"); }

/* Any other trap is a bug: stop where a debugger shows mcause and mepc. */
static void bsp_fatal(void)
{
    for (;;) {
    }
}

/* mtvec points here (direct mode, start.S). The attribute saves every register the handler
   and its callees may change, the F registers included on RV32IMF, and returns with mret. */
__attribute__((interrupt("machine"), aligned(4))) void bsp_trap_entry(void)
{
    uint32_t cause;
    __asm__ volatile("csrr %0, mcause" : "=r"(cause));
    if (cause == MCAUSE_MACHINE_TIMER) {
        BSP_SAMPLE_IRQ_HANDLER();
        return;
    }
    bsp_fatal();
}
