// SPDX-License-Identifier: GPL-2.0
/*
 * spi-adc-sim: a software SPI controller with an emulated MCP3208 on chip select 0, bound to
 * spidev so that user space sees /dev/spidevB.0. softfinger's kernel-device tests use it to run
 * the real spidev driver path: the test's plant writes the eight 12-bit channel codes to
 * /sys/devices/platform/spi-adc-sim/codes, the ADC driver under test reads them with real SPI
 * messages. Writing 1 to .../fail makes every transfer fail with -EIO (a dead bus);
 * .../conversions counts the conversions answered.
 */
#include <linux/module.h>
#include <linux/platform_device.h>
#include <linux/spi/spi.h>
#include <linux/spinlock.h>
#include <linux/slab.h>

#define CHANNELS 8

static struct platform_device *sim_pdev;
static struct spi_controller *sim_ctlr;
static DEFINE_SPINLOCK(sim_lock);
static u16 sim_codes[CHANNELS];
static bool sim_fail;
static u64 sim_conversions;

/* MCP3208 single-ended frame: byte 0 = 0 0 0 0 0 START SGL D2, byte 1 = D1 D0 x x x x x x;
 * the answer is B11..B8 in the low nibble of byte 1 and B7..B0 in byte 2. */
static int sim_transfer_one(struct spi_controller *ctlr, struct spi_device *spi,
			    struct spi_transfer *t)
{
	const u8 *tx = t->tx_buf;
	u8 *rx = t->rx_buf;
	unsigned long flags;
	unsigned int i;

	if (READ_ONCE(sim_fail))
		return -EIO;
	for (i = 0; i + 3 <= t->len; i += 3) {
		u8 b0 = tx ? tx[i] : 0, b1 = tx ? tx[i + 1] : 0;
		u16 code = 0;

		if ((b0 & 0x04) && (b0 & 0x02)) {
			unsigned int ch = ((b0 & 0x01) << 2) | (b1 >> 6);

			spin_lock_irqsave(&sim_lock, flags);
			code = sim_codes[ch];
			sim_conversions++;
			spin_unlock_irqrestore(&sim_lock, flags);
		}
		if (rx) {
			rx[i] = 0;
			rx[i + 1] = (code >> 8) & 0x0f;
			rx[i + 2] = code & 0xff;
		}
	}
	return 0;
}

static ssize_t codes_store(struct device *dev, struct device_attribute *attr, const char *buf,
			   size_t count)
{
	unsigned int v[CHANNELS];
	unsigned long flags;
	int n, i;

	n = sscanf(buf, "%u %u %u %u %u %u %u %u", &v[0], &v[1], &v[2], &v[3], &v[4], &v[5], &v[6],
		   &v[7]);
	if (n < 1)
		return -EINVAL;
	for (i = 0; i < n; i++)
		if (v[i] > 4095)
			return -ERANGE;
	spin_lock_irqsave(&sim_lock, flags);
	for (i = 0; i < n; i++)
		sim_codes[i] = v[i];
	spin_unlock_irqrestore(&sim_lock, flags);
	return count;
}

static ssize_t codes_show(struct device *dev, struct device_attribute *attr, char *buf)
{
	return sysfs_emit(buf, "%u %u %u %u %u %u %u %u\n", sim_codes[0], sim_codes[1], sim_codes[2],
			  sim_codes[3], sim_codes[4], sim_codes[5], sim_codes[6], sim_codes[7]);
}
static DEVICE_ATTR_RW(codes);

static ssize_t fail_store(struct device *dev, struct device_attribute *attr, const char *buf,
			  size_t count)
{
	bool v;

	if (kstrtobool(buf, &v))
		return -EINVAL;
	WRITE_ONCE(sim_fail, v);
	return count;
}

static ssize_t fail_show(struct device *dev, struct device_attribute *attr, char *buf)
{
	return sysfs_emit(buf, "%d\n", READ_ONCE(sim_fail));
}
static DEVICE_ATTR_RW(fail);

static ssize_t conversions_show(struct device *dev, struct device_attribute *attr, char *buf)
{
	return sysfs_emit(buf, "%llu\n", READ_ONCE(sim_conversions));
}
static DEVICE_ATTR_RO(conversions);

static struct attribute *sim_attrs[] = {
	&dev_attr_codes.attr,
	&dev_attr_fail.attr,
	&dev_attr_conversions.attr,
	NULL,
};

static const struct attribute_group sim_group = { .attrs = sim_attrs };

static int __init sim_init(void)
{
	struct spi_device *spi;
	int ret;

	sim_pdev = platform_device_register_simple("spi-adc-sim", -1, NULL, 0);
	if (IS_ERR(sim_pdev))
		return PTR_ERR(sim_pdev);
	ret = sysfs_create_group(&sim_pdev->dev.kobj, &sim_group);
	if (ret)
		goto unregister_pdev;

	sim_ctlr = spi_alloc_master(&sim_pdev->dev, 0);
	if (!sim_ctlr) {
		ret = -ENOMEM;
		goto remove_group;
	}
	sim_ctlr->bus_num = -1;
	sim_ctlr->num_chipselect = 1;
	sim_ctlr->mode_bits = SPI_CPOL | SPI_CPHA;
	sim_ctlr->bits_per_word_mask = SPI_BPW_MASK(8);
	sim_ctlr->max_speed_hz = 20000000;
	sim_ctlr->transfer_one = sim_transfer_one;
	ret = spi_register_controller(sim_ctlr);
	if (ret) {
		spi_controller_put(sim_ctlr);
		goto remove_group;
	}

	spi = spi_alloc_device(sim_ctlr);
	if (!spi) {
		ret = -ENOMEM;
		goto unregister_ctlr;
	}
	spi->max_speed_hz = 1000000;
	spi->chip_select = 0;
	spi->mode = SPI_MODE_0;
	spi->bits_per_word = 8;
	strscpy(spi->modalias, "spidev", sizeof(spi->modalias));
	/* spidev's id table has no "spidev" entry in 6.1: bind by override. */
	spi->driver_override = kstrdup("spidev", GFP_KERNEL);
	ret = spi_add_device(spi);
	if (ret) {
		spi_dev_put(spi);
		goto unregister_ctlr;
	}
	return 0;

unregister_ctlr:
	spi_unregister_controller(sim_ctlr);
remove_group:
	sysfs_remove_group(&sim_pdev->dev.kobj, &sim_group);
unregister_pdev:
	platform_device_unregister(sim_pdev);
	return ret;
}

static void __exit sim_exit(void)
{
	spi_unregister_controller(sim_ctlr);
	sysfs_remove_group(&sim_pdev->dev.kobj, &sim_group);
	platform_device_unregister(sim_pdev);
}

module_init(sim_init);
module_exit(sim_exit);
MODULE_DESCRIPTION("Software SPI controller with an emulated MCP3208, for softfinger's tests");
MODULE_LICENSE("GPL");
