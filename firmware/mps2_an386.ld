/*
 * Linker script of the test image for QEMU's mps2-an386 (Arm MPS2 board, AN386 FPGA image:
 * Cortex-M4 with FPU).
 *
 * Memory map of AN385/AN386 as QEMU models it (hw/arm/mps2.c, docs/system/arm/mps2.rst):
 *   0x00000000  4 MiB  ZBT SSRAM1     code and constants; the vector table at 0 (VTOR reset
 *                                     value); mirrored at 0x00400000
 *   0x01000000 16 KiB  FPGA block RAM (unused here)
 *   0x20000000  4 MiB  ZBT SSRAM2&3   data, bss and the stack; mirrored at 0x20400000
 *   0x21000000 16 MiB  PSRAM          (unused here)
 * QEMU's -kernel loads the ELF segments into these RAMs; SSRAM1 stands in for flash, so .data
 * is still copied from its load address by the start-up code as it would be on a real part.
 */
ENTRY(Reset_Handler)

MEMORY
{
    CODE (rx)  : ORIGIN = 0x00000000, LENGTH = 4M
    RAM  (rwx) : ORIGIN = 0x20000000, LENGTH = 4M
}

/* Stack reserved at the top of RAM (the kernel itself needs well under 1 KiB). */
_stack_size = 16K;
_estack = ORIGIN(RAM) + LENGTH(RAM);

SECTIONS
{
    .isr_vector :
    {
        KEEP(*(.isr_vector))
    } > CODE

    .text :
    {
        *(.text .text.*)
        *(.rodata .rodata.*)
        . = ALIGN(4);
    } > CODE

    /* Unwind tables that libgcc / newlib objects may carry. */
    .ARM.extab : { *(.ARM.extab* .gnu.linkonce.armextab.*) } > CODE
    .ARM.exidx :
    {
        __exidx_start = .;
        *(.ARM.exidx* .gnu.linkonce.armexidx.*)
        __exidx_end = .;
    } > CODE

    .data :
    {
        . = ALIGN(4);
        _sdata = .;
        *(.data .data.*)
        . = ALIGN(4);
        _edata = .;
    } > RAM AT > CODE
    _sidata = LOADADDR(.data);

    .bss (NOLOAD) :
    {
        . = ALIGN(4);
        _sbss = .;
        *(.bss .bss.*)
        *(COMMON)
        . = ALIGN(4);
        _ebss = .;
    } > RAM

    /* newlib's sbrk (never called here) grows the heap from `end`. */
    end = _ebss;

    ASSERT(_ebss + _stack_size <= _estack, "RAM overflow: .data + .bss leave no room for the stack")
}
