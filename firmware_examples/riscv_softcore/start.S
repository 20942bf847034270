/* start.S: reset entry of the RV32 soft-core: registers, trap vector, FPU, .data, .bss. */
    .section .text.start, "ax"
    .globl _start
_start:
    .option push
    .option norelax
    la gp, __global_pointer$
    .option pop
    la sp, __stack_top

    /* direct mode: every trap enters bsp_trap_entry, which reads mcause */
    la t0, bsp_trap_entry
    csrw mtvec, t0

#ifdef __riscv_flen
    /* mstatus.FS = Initial: with FS = Off (the reset value) the first F instruction traps.
       fcsr = 0: round to nearest, no flags; the bit-exact regulator needs that rounding. */
    li t0, 0x2000
    csrs mstatus, t0
    csrw fcsr, zero
#endif

    la t0, __data_load
    la t1, __data_start
    la t2, __data_end
1:  bgeu t1, t2, 2f
    lw t3, 0(t0)
    sw t3, 0(t1)
    addi t0, t0, 4
    addi t1, t1, 4
    j 1b
2:
    la t1, __bss_start
    la t2, __bss_end
3:  bgeu t1, t2, 4f
    sw zero, 0(t1)
    addi t1, t1, 4
    j 3b
4:
    call main
5:  wfi
    j 5b
