/*
 * startup.c: the vector table and the reset handler of a bare-metal Cortex-M4F.
 */
#include <stdint.h>

extern uint32_t _sidata[], _sdata[], _edata[], _sbss[], _ebss[], _estack[];
int main(void);

#define SCB_CPACR (*(volatile uint32_t *)0xE000ED88u)

void Reset_Handler(void);

/* Any vector the application does not define spins here, where a debugger shows it. */
void Default_Handler(void)
{
    for (;;) {
    }
}

#define WEAK_VECTOR(name) void name(void) __attribute__((weak, alias("Default_Handler")))
WEAK_VECTOR(NMI_Handler);
WEAK_VECTOR(HardFault_Handler);
WEAK_VECTOR(MemManage_Handler);
WEAK_VECTOR(BusFault_Handler);
WEAK_VECTOR(UsageFault_Handler);
WEAK_VECTOR(SVC_Handler);
WEAK_VECTOR(DebugMon_Handler);
WEAK_VECTOR(PendSV_Handler);
WEAK_VECTOR(SysTick_Handler);
WEAK_VECTOR(TIMER0_IRQHandler);

typedef void (*vector_t)(void);

/* 16 system exceptions, then the board's 32 interrupt lines; the timer is IRQ 8. */
__attribute__((section(".isr_vector"), used)) const vector_t vector_table[16 + 32] = {
    (vector_t)(uintptr_t)_estack,
    Reset_Handler,
    NMI_Handler,
    HardFault_Handler,
    MemManage_Handler,
    BusFault_Handler,
    UsageFault_Handler,
    0, 0, 0, 0,
    SVC_Handler,
    DebugMon_Handler,
    0,
    PendSV_Handler,
    SysTick_Handler,
    [16 + 8] = TIMER0_IRQHandler,
};

void Reset_Handler(void)
{
    /* CP10 and CP11 full access before the first floating-point instruction, which would
       otherwise raise a UsageFault (NOCP). FPSCR keeps its reset value: flush-to-zero off,
       round to nearest, which the bit-exact regulator needs. */
    SCB_CPACR |= 0xFu << 20;
    __asm__ volatile("dsb\n\tisb" ::: "memory");

    /* volatile: the compiler must not turn these loops into memcpy/memset calls, which a
       bare-metal link does not have */
    const volatile uint32_t *src = _sidata;
    for (volatile uint32_t *dst = _sdata; dst < _edata;) {
        *dst++ = *src++;
    }
    for (volatile uint32_t *dst = _sbss; dst < _ebss;) {
        *dst++ = 0u;
    }
    (void)main();
    for (;;) {
    }
}
