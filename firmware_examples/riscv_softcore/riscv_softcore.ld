/* riscv_softcore.ld: the simulated NEORV32-like SoC: 64 KiB of instruction memory at 0, 16 KiB
   of data memory at 0x80000000. Adjust MEMORY to your SoC; the sections need no change. */
MEMORY
{
    IMEM (rx)  : ORIGIN = 0x00000000, LENGTH = 64K
    DMEM (rwx) : ORIGIN = 0x80000000, LENGTH = 16K
}

ENTRY(_start)

SECTIONS
{
    .text : { KEEP(*(.text.start)) *(.text .text.*) } > IMEM
    .rodata : { *(.rodata .rodata.* .srodata .srodata.*) . = ALIGN(4); } > IMEM

    .data : ALIGN(4)
    {
        __data_start = .;
        *(.data .data.*)
        __global_pointer$ = . + 0x800;
        *(.sdata .sdata.*)
        . = ALIGN(4);
        __data_end = .;
    } > DMEM AT > IMEM
    __data_load = LOADADDR(.data);

    .bss (NOLOAD) : ALIGN(4)
    {
        __bss_start = .;
        *(.sbss .sbss.* .bss .bss.* COMMON)
        . = ALIGN(4);
        __bss_end = .;
    } > DMEM

    __stack_top = ORIGIN(DMEM) + LENGTH(DMEM);
    ASSERT(__stack_top - __bss_end >= 4096, "less than 4 KiB of data memory left for the stack")
}
