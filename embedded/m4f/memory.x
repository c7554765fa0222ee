/* QEMU's mps2-an386 (AN386: the AN385 FPGA image with a Cortex-M4F), as
   hw/arm/mps2.c maps it and `info mtree` shows: ZBT SSRAM1, 4 MiB at
   0x00000000 (code: the vector table and the image are loaded there), and
   ZBT SSRAM2&3, 4 MiB at 0x20000000 (data, bss, stack). */
MEMORY
{
  FLASH : ORIGIN = 0x00000000, LENGTH = 4M
  RAM : ORIGIN = 0x20000000, LENGTH = 4M
}
